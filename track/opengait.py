"""OpenGait silhouettes in: ``.pkl`` sequences read without running code, and OpenGait trees listed.

OpenGait (Fan et al., CVPR 2023) keeps every dataset it supports (CASIA-B,
OU-MVLP, GREW, Gait3D) as ``ROOT/<id>/<type>/<view>/<view>.pkl``, each a
pickled ``uint8`` array (frames, H, W) of pre-cropped, height-normalized
silhouettes (``dualgait render opengait`` writes the same). Unpickling can run
any code a file asks for, so :func:`read_pkl` unpickles with
:class:`ArrayUnpickler`, which resolves only the few numpy globals an array
needs and refuses every other one before anything is called.
"""

from __future__ import annotations

import io
import os
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dualgait.render.errors import DualgaitInputError

OPENGAIT_FPS = 25.0  # CASIA-B, OU-MVLP and GREW are 25 fps; a .pkl does not say
MAX_PKL_BYTES = 2 ** 30  # a silhouette sequence is megabytes; refuse to read a file past this

# (module, name) -> the object; numpy 2 writes numpy._core, numpy 1 numpy.core: both map here
_ALLOWED = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("numpy.core.multiarray", "_reconstruct"): np.core.multiarray._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): np.core.multiarray._reconstruct,
    ("numpy.core.multiarray", "scalar"): np.core.multiarray.scalar,
    ("numpy._core.multiarray", "scalar"): np.core.multiarray.scalar,
    ("numpy.core.numeric", "_frombuffer"): np.core.numeric._frombuffer,
    ("numpy._core.numeric", "_frombuffer"): np.core.numeric._frombuffer,
    ("_codecs", "encode"): __import__("codecs").encode,  # protocol 2 writes bytes as encode(str, latin1)
}


class ArrayUnpickler(pickle.Unpickler):
    """An unpickler that builds numpy arrays and nothing else.

    ``find_class`` is the only way a pickle reaches a callable; every global
    not in the allow-list (numpy's array reconstruction, ``dtype``, and the
    ``bytes`` decoder of protocol 2) raises :class:`pickle.UnpicklingError`
    before it is looked up, let alone called. Object arrays are refused too:
    their elements would be arbitrary Python objects.
    """

    def find_class(self, module: str, name: str):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"refused global {module}.{name} (only numpy arrays "
                                         "are read)") from None

    def persistent_load(self, pid):
        raise pickle.UnpicklingError("refused persistent id (only numpy arrays are read)")


def read_pkl(path: str | os.PathLike) -> np.ndarray:
    """The (T, H, W) ``uint8`` silhouettes of an OpenGait ``.pkl``, unpickled without running code.

    Anything but one numeric 3-D array (another object, an object array, a
    global outside :class:`ArrayUnpickler`'s list) raises
    :class:`DualgaitInputError` in one line.
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_PKL_BYTES:
            raise DualgaitInputError(path, f"larger than {MAX_PKL_BYTES >> 20} MB: not a silhouette "
                                     "sequence")
        data = path.read_bytes()
    except FileNotFoundError:
        raise DualgaitInputError(path, "no such file") from None
    except OSError as err:
        raise DualgaitInputError(path, f"cannot read: {err.strerror or err}") from None
    try:
        arr = ArrayUnpickler(io.BytesIO(data)).load()
    except pickle.UnpicklingError as err:
        raise DualgaitInputError(path, f"not loaded, {err}") from None
    except (EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError, MemoryError,
            OverflowError) as err:
        raise DualgaitInputError(path, f"not a pickled numpy array ({type(err).__name__}: {err})") \
            from None
    if isinstance(arr, (list, tuple)) and len(arr) == 1:  # some exports wrap the array in a list
        arr = arr[0]
    if not isinstance(arr, np.ndarray):
        raise DualgaitInputError(path, f"holds a {type(arr).__name__}, not a (frames, H, W) array")
    if arr.dtype.kind not in "biuf":
        raise DualgaitInputError(path, f"array of dtype {arr.dtype} is not silhouettes")
    if arr.ndim != 3 or arr.shape[0] == 0 or min(arr.shape[1:]) < 8:
        raise DualgaitInputError(path, f"array of shape {arr.shape} is not (frames, H, W) silhouettes")
    return arr


def silhouettes_of(arr: np.ndarray) -> np.ndarray:
    """Boolean silhouettes of an OpenGait array: its 0..255 anti-aliased edges thresholded at 128
    (OpenGait's pretreatment), a 0..1 array at 0.5."""
    if arr.dtype == bool:
        return arr.copy()
    top = float(np.nanmax(arr, initial=0))
    return arr >= (0.5 if top <= 1.0 else 128)


@dataclass(frozen=True)
class OpenGaitSequence:
    """One sequence of an OpenGait tree: ``ROOT/subject/kind/view/<file>.pkl``."""

    subject: str
    kind: str  # OpenGait's "type": nm-01, bg-02, cl-01 ... on CASIA-B
    view: str
    path: Path

    @property
    def view_deg(self) -> float | None:
        """The view folder as degrees, where it is a number (CASIA-B's ``000`` ... ``180``)."""
        try:
            return float(self.view)
        except ValueError:
            return None


def sequence_pkl(folder: str | os.PathLike) -> Path | None:
    """The ``.pkl`` of an OpenGait sequence folder (``view/``): ``view.pkl``, else its only ``.pkl``."""
    folder = Path(folder)
    own = folder / f"{folder.name}.pkl"
    if own.is_file():
        return own
    pkls = sorted(folder.glob("*.pkl"))
    return pkls[0] if len(pkls) == 1 else None


def opengait_sequences(root: str | os.PathLike) -> list[OpenGaitSequence]:
    """Every sequence of an OpenGait tree, sorted by subject, type and view.

    ``root`` may be the dataset root (``id/type/view/``), one subject
    (``type/view/``) or one type (``view/``); the listing always names
    subject, type and view from the three folders holding each ``.pkl``.
    """
    root = Path(root)
    if not root.is_dir():
        raise DualgaitInputError(root, "not a folder")
    seqs = []
    for pkl in sorted(root.rglob("*.pkl")):
        view_dir = pkl.parent
        if sequence_pkl(view_dir) != pkl:  # several stray .pkl in one folder: not OpenGait's layout
            continue
        names = (["", "", ""] + list(view_dir.resolve().parts))[-3:]
        seqs.append(OpenGaitSequence(names[0], names[1], names[2], pkl))
    return seqs
