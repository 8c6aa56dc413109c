"""Small BVH texts and motions built in code, for tests that need no data."""

from __future__ import annotations

CHAIN_BVH = """HIERARCHY
ROOT Root
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Arm
\t{
\t\tOFFSET 1 0 0
\t\tCHANNELS 6 Xrotation Zposition Xposition Yposition Zrotation Yrotation
\t\tJOINT Hand
\t\t{
\t\t\tOFFSET 0 2 0
\t\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 1 0
\t\t\t}
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 0 -1 0
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -1 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 1 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 0 1 0 0 0 0 0 0 0 0 0
"""
