"""The map file: one small, versioned, self-describing file per trained map.

A signature, then a zlib stream holding a JSON header (format, version, provenance, the model's
class and hyper-parameters, a table of arrays in the manner of *safetensors*) and the learned
arrays' raw little-endian bytes. Nothing is ever unpickled, so a map file from anywhere is safe to
open; the zlib checksum catches a truncated or corrupted file; the reader inflates only what the
checked header declares (at most :data:`MAX_BODY_BYTES`), so a compression bomb costs nothing.
Loading validates every array (shapes, finiteness, positive-definite covariances) and raises
:class:`hecmap.errors.MapFileError` naming the file and the field; writes are atomic. The layout
is specified in ``docs/formats.md`` (map files).

Version 2 adds the levels of detail and the contour calibrations (:mod:`hecmap.levels`): level 0
stays in ``means_``, ``covariances_``, ``counts_`` as in version 1; the finer levels' nodes are
stacked in ``level_means_`` / ``level_covariances_`` / ``level_counts_`` / ``level_parents_``
with ``level_sizes_`` (nodes per level, level 0 first), and ``calibration_radii_`` holds one row
of radii per level at the confidences ``calibration_p_``. Version 1 files still load (one level,
chi-square contours).
"""

from __future__ import annotations

import json
import math
import os
import struct
import zlib
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from hecmap._atomic import atomic_write
from hecmap.errors import MapFileError
from hecmap.io._files import ReadLimits, read_bounded

__all__ = [
    "MAP_FORMAT",
    "MAP_FORMAT_VERSION",
    "MAP_SUFFIX",
    "MapFileError",
    "decode_map",
    "encode_map",
    "load_map",
    "read_header",
    "save_map",
]

#: The format name every map file's header carries.
MAP_FORMAT = "hecmap-map"
#: Version of the layout written by this hecmap; files with a larger version are refused.
#: Version 2 adds the levels of detail with their contour calibrations and the optional explored
#: space (arrays ``explored_coords_``, ``explored_rings_``, ``explored_polygons_``: shapely's
#: ragged layout of a MultiPolygon); version 1 files have neither.
MAP_FORMAT_VERSION = 2
#: Conventional file name suffix.
MAP_SUFFIX = ".map"

MAGIC = b"\x89HECMAP\n"
#: Largest array data accepted (bounds memory on hostile files): 256 MiB, a map of ~10^6 nodes.
MAX_BODY_BYTES = 1 << 28
#: Largest JSON header accepted: 1 MiB.
MAX_HEADER_BYTES = 1 << 20

#: Stored dtype -> dtype on load. Integer arrays are stored in the narrowest signed type that holds
#: their values (lossless) and always come back as int64.
_DTYPES: dict[str, type[np.generic]] = {
    "<f8": np.float64,
    "<f4": np.float32,
    "|i1": np.int64,
    "<i2": np.int64,
    "<i4": np.int64,
    "<i8": np.int64,
    "|b1": np.bool_,
}
#: Learned attributes a map must hold; everything else ending in ``_`` is optional.
_REQUIRED = ("means_", "covariances_", "counts_")
#: Learned attributes not written (the per-epoch training history can be large and is rebuilt).
_SKIPPED = frozenset({"history_", "explored_"})
#: The arrays that hold the explored space (see :func:`hecmap.explored.to_arrays`).
_EXPLORED = ("explored_coords_", "explored_rings_", "explored_polygons_")


# ---------------------------------------------------------------------------------- writing
def _json_safe(value: Any) -> tuple[bool, Any]:
    """``(ok, value)``: whether ``value`` survives a JSON round trip unchanged, and the value."""
    if value is None or isinstance(value, bool | str):
        return True, value
    if isinstance(value, int | np.integer):
        return True, int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        return (bool(np.isfinite(v)), v)
    if isinstance(value, list | tuple):
        items = [_json_safe(v) for v in value]
        if all(ok for ok, _ in items):
            return True, [v for _, v in items]
    return False, None


def _narrow_int(arr: np.ndarray) -> str:
    """The narrowest little-endian signed integer dtype holding every value of ``arr``."""
    lo, hi = (int(arr.min()), int(arr.max())) if arr.size else (0, 0)
    for code in ("|i1", "<i2", "<i4"):
        info = np.iinfo(np.dtype(code))
        if info.min <= lo and hi <= info.max:
            return code
    return "<i8"


def _learned_state(model: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The model's learned attributes split into arrays and JSON scalars."""
    for name in _REQUIRED:
        if not hasattr(model, name):
            raise ValueError(f"cannot save a map without {name!r}: is the model fitted?")
    arrays: dict[str, np.ndarray] = {}
    scalars: dict[str, Any] = {}
    state = dict(vars(model))
    if hasattr(type(model), "levels_"):  # version 2: the levels of detail and calibrations
        from hecmap.levels import pack_levels

        try:
            levels = model.levels_
        except ValueError:  # nodes that are no map (the loader then names the bad field)
            levels = None
        if levels is not None:
            state.update(pack_levels(levels))
    for name, value in sorted(state.items()):
        if not name.endswith("_") or name.startswith("_") or name in _SKIPPED:
            continue
        if isinstance(value, np.ndarray):
            arr = np.ascontiguousarray(value)
            if arr.dtype.kind == "f":
                arr = arr.astype("<f8" if arr.dtype.itemsize > 4 else "<f4", copy=False)
            elif arr.dtype.kind in "iu":
                arr = arr.astype(_narrow_int(arr), copy=False)
            elif arr.dtype.kind == "b":
                arr = arr.astype("|b1", copy=False)
            else:
                continue
            arrays[name] = arr
        else:
            ok, v = _json_safe(value)
            if ok:
                scalars[name] = v
    for name in _REQUIRED:
        if name not in arrays:
            raise ValueError(f"cannot save a map: {name!r} is not a numpy array")
    return arrays, scalars


def _model_params(model: Any) -> tuple[dict[str, Any], list[str]]:
    get = getattr(model, "get_params", None)
    raw: dict[str, Any] = dict(get(deep=False)) if callable(get) else {}
    params: dict[str, Any] = {}
    dropped: list[str] = []
    for key, value in sorted(raw.items()):
        ok, v = _json_safe(value)
        if ok:
            params[key] = v
        else:  # e.g. a numpy Generator as random_state: not reproducible from a file
            params[key] = None
            dropped.append(key)
    return params, dropped


def encode_map(
    model: Any,
    *,
    source: str = "",
    extra: dict[str, Any] | None = None,
    retained: bool = True,
) -> bytes:
    """The bytes of the map file of ``model`` (see the module docstring for the layout).

    Parameters
    ----------
    model : HECKohonen or EuclideanKohonen (or any object with ``means_``, ``covariances_``,
        ``counts_``)
        The fitted map. All its public learned attributes (names ending in ``_``) that are
        numeric arrays or JSON scalars are stored, except ``history_``.
    source : str
        Provenance: the log the map was trained on.
    extra : dict, optional
        More provenance (must be JSON-serialisable), e.g. training time or held-out scores.
    retained : bool
        Store the retained points (default). Without them the file holds only the nodes: smaller,
        but :meth:`HECKohonen.update` then has no memory of the old data to bias it.
    """
    data = _encode(model, source=source, extra=extra, retained=retained)
    try:  # what is saved must load: run every check the reader runs (a few ms for a map)
        decode_map(data, source or "<model>")
    except MapFileError as exc:
        raise ValueError(f"this model cannot be saved, it would not load: {exc.reason}") from None
    return data


def _encode(
    model: Any,
    *,
    source: str = "",
    extra: dict[str, Any] | None = None,
    retained: bool = True,
) -> bytes:
    """:func:`encode_map` without the final check (tests use it to build hostile files)."""
    arrays, scalars = _learned_state(model)
    if not retained:
        for name in ("retained_points_", "retained_labels_"):
            if name in arrays:
                arrays[name] = arrays[name][:0]
    means = arrays["means_"]
    if means.ndim != 2:
        raise ValueError(f"means_ must be (K, d), got shape {means.shape}")
    from hecmap.explored import explored_space, to_arrays

    space = explored_space(model)
    if space is not None:
        arrays.update(to_arrays(space))
    params, dropped = _model_params(model)
    if extra is not None:
        try:
            extra = json.loads(json.dumps(extra, allow_nan=False))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"extra must be JSON-serialisable: {exc}") from None
    from hecmap import __version__

    table = []
    offset = 0
    for name, arr in arrays.items():
        table.append(
            {"name": name, "dtype": arr.dtype.str, "shape": list(arr.shape), "offset": offset}
        )
        offset += arr.nbytes
    header = {
        "format": MAP_FORMAT,
        "version": MAP_FORMAT_VERSION,
        "hecmap": __version__,
        "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "source": str(source),
        "model": type(model).__name__,
        "params": params,
        "params_not_stored": dropped,
        "n_features": int(means.shape[1]),
        "n_nodes": int(means.shape[0]),
        "attributes": scalars,
        "arrays": table,
        "extra": extra or {},
    }
    head = json.dumps(header, separators=(",", ":"), allow_nan=False).encode("utf-8")
    body = b"".join([struct.pack("<I", len(head)), head, *(a.tobytes() for a in arrays.values())])
    return MAGIC + zlib.compress(body, 9)


def save_map(
    model: Any,
    path: str | os.PathLike[str],
    *,
    source: str = "",
    extra: dict[str, Any] | None = None,
    retained: bool = True,
) -> Path:
    """Write ``model`` to ``path`` atomically; returns the path.

    The file appears complete or not at all: a failure leaves any previous file at ``path``
    untouched and removes the temporary file. See :func:`encode_map` for the parameters.

    Raises
    ------
    MapFileError
        If the file cannot be written (the message names the path and the OS error).
    ValueError
        If ``model`` is not fitted or ``extra`` is not JSON-serialisable.
    """
    target = Path(path)
    try:
        data = encode_map(model, source=source, extra=extra, retained=retained)
    except MapFileError:
        raise
    except ValueError as exc:
        raise MapFileError(target, f"not written: {exc}") from None
    if target.is_dir():
        raise MapFileError(target, "is a folder; give a file name for the map")
    try:
        return atomic_write(target, data)
    except OSError as exc:
        raise MapFileError(target, f"could not write the map: {exc.strerror or exc}") from exc


# ---------------------------------------------------------------------------------- reading
def _read_bytes(path: Path) -> bytes:
    """The file's bytes: a regular file only, at most :data:`MAX_BODY_BYTES`."""
    limits = ReadLimits(max_bytes=MAX_BODY_BYTES)
    return read_bounded(path, MapFileError, limits, what="map file", inflate=False)


class _Inflater:
    """Inflate a zlib stream a declared number of bytes at a time (bounded memory)."""

    def __init__(self, data: bytes, path: str | Path) -> None:
        self.z = zlib.decompressobj()
        self.tail = data
        self.path = path

    def _step(self, limit: int) -> bytes:
        try:
            chunk = self.z.decompress(self.tail, limit)
        except zlib.error as exc:
            raise MapFileError(
                self.path, f"corrupt map file (bad compressed data: {exc})"
            ) from None
        self.tail = self.z.unconsumed_tail
        return chunk

    def take(self, n: int, what: str) -> bytes:
        """Exactly ``n`` more bytes of the body, or a MapFileError naming ``what`` was cut."""
        parts: list[bytes] = []
        got = 0
        while got < n:
            before = len(self.tail)
            chunk = self._step(n - got)
            if not chunk and (self.z.eof or len(self.tail) == before):
                raise MapFileError(self.path, f"truncated map file (the {what} is cut short)")
            parts.append(chunk)
            got += len(chunk)
        return b"".join(parts)

    def finish(self) -> None:
        """Check the stream ends here, with its checksum, and nothing follows it."""
        while not self.z.eof:
            before = len(self.tail)
            if self._step(1):
                raise MapFileError(self.path, "unexpected bytes after the arrays")
            if len(self.tail) == before:
                raise MapFileError(self.path, "truncated map file (the compressed data ends early)")
        if self.z.unused_data:
            raise MapFileError(
                self.path, f"{len(self.z.unused_data)} unexpected bytes after the map"
            )


def _signature(data: bytes, path: str | Path) -> None:
    if not data.startswith(MAGIC):
        if not data:
            what = "empty file"
        elif data.startswith(b"PK\x03\x04"):
            what = "a zip/npz archive"
        elif MAGIC.startswith(data):
            what = "truncated inside the file signature"
        else:
            what = f"unknown signature {data[:8]!r}"
        raise MapFileError(path, f"not a hecmap map file ({what})")


def _unpack(
    data: bytes, path: str | Path, header_only: bool = False
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Check the signature, inflate and check the header, then (unless ``header_only``) the
    arrays it declares; returns ``(header, arrays)``. Memory stays bounded by what the checked
    header declares, so a small hostile file cannot inflate to gigabytes."""
    _signature(data, path)
    inflater = _Inflater(data[len(MAGIC) :], path)
    (n_head,) = struct.unpack("<I", inflater.take(4, "header length"))
    if n_head > MAX_HEADER_BYTES:
        raise MapFileError(path, f"bad map header (declares {n_head:,} bytes)")
    try:
        header = json.loads(inflater.take(n_head, "header").decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MapFileError(path, f"bad map header ({exc})") from None
    if not isinstance(header, dict):
        raise MapFileError(path, "bad map header (not a JSON object)")
    _check_header(header, path)
    if header_only:
        return header, {}
    table = _table(header, path)
    total = sum(nbytes for *_, nbytes in table)
    if total > MAX_BODY_BYTES:
        raise MapFileError(path, f"map file declares {total:,} bytes of arrays; refused")
    payload = inflater.take(total, "array data")
    inflater.finish()
    arrays: dict[str, np.ndarray] = {}
    for name, dtype, shape, offset, nbytes in table:
        count = nbytes // np.dtype(dtype).itemsize
        arr = np.frombuffer(payload, dtype=np.dtype(dtype), count=count, offset=offset)
        arrays[name] = arr.reshape(shape).astype(_DTYPES[dtype], copy=True)
    return header, arrays


def _check_header(header: dict[str, Any], path: str | Path) -> None:
    fmt = header.get("format")
    if fmt != MAP_FORMAT:
        raise MapFileError(path, f"not a hecmap map file (format {fmt!r}, expected {MAP_FORMAT!r})")
    version = header.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise MapFileError(path, f"bad format version {version!r}")
    if version > MAP_FORMAT_VERSION:
        raise MapFileError(
            path,
            f"written by a newer hecmap ({header.get('hecmap', '?')}, format version {version}; "
            f"this hecmap reads up to {MAP_FORMAT_VERSION}): upgrade hecmap to read it",
        )
    for key, kind in (
        ("n_features", int),
        ("n_nodes", int),
        ("params", dict),
        ("attributes", dict),
        ("arrays", list),
        ("source", str),
        ("model", str),
    ):
        value = header.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise MapFileError(path, f"bad map header: {key!r} is missing or not {kind.__name__}")
    if header["n_features"] < 1 or header["n_nodes"] < 1:
        raise MapFileError(path, "bad map header: n_features and n_nodes must be at least 1")


def _table(header: dict[str, Any], path: str | Path) -> list[tuple[str, str, list[int], int, int]]:
    """The checked array table: ``(name, dtype, shape, offset, nbytes)`` per array, contiguous."""
    table: list[tuple[str, str, list[int], int, int]] = []
    seen: set[str] = set()
    end = 0
    for i, entry in enumerate(header["arrays"]):
        if not isinstance(entry, dict):
            raise MapFileError(path, f"bad array table entry {i}")
        name = entry.get("name")
        dtype = entry.get("dtype")
        shape = entry.get("shape")
        offset = entry.get("offset")
        if not isinstance(name, str) or not name.endswith("_") or name.startswith("_"):
            raise MapFileError(path, f"bad array name {name!r} in entry {i}")
        if name in seen:
            raise MapFileError(path, f"array {name!r} stored twice")
        seen.add(name)
        if not isinstance(dtype, str) or dtype not in _DTYPES:
            raise MapFileError(path, f"array {name!r} has unsupported dtype {dtype!r}")
        if (
            not isinstance(shape, list)
            or len(shape) > 4
            or not all(
                isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 1 << 31 for s in shape
            )
        ):
            raise MapFileError(path, f"array {name!r} has a bad shape {shape!r}")
        if offset != end or isinstance(offset, bool):
            raise MapFileError(path, f"array {name!r} has a bad offset {offset!r}")
        nbytes = math.prod(shape) * np.dtype(dtype).itemsize
        if nbytes > MAX_BODY_BYTES:
            raise MapFileError(path, f"array {name!r} declares {nbytes:,} bytes; refused")
        table.append((name, dtype, shape, end, nbytes))
        end += nbytes
    return table


def _check_arrays(arrays: dict[str, np.ndarray], header: dict[str, Any], path: str | Path) -> None:
    k, d = header["n_nodes"], header["n_features"]
    expected = {
        "means_": (k, d),
        "covariances_": (k, d, d),
        "counts_": (k,),
    }
    for name, shape in expected.items():
        if name not in arrays:
            raise MapFileError(path, f"field {name!r} is missing")
        if arrays[name].shape != shape:
            raise MapFileError(
                path, f"field {name!r} has shape {arrays[name].shape}, expected {shape}"
            )
    if "retained_points_" in arrays:
        pts = arrays["retained_points_"]
        if pts.ndim != 2 or pts.shape[1] != d:
            raise MapFileError(
                path, f"field 'retained_points_' has shape {pts.shape}, expected (R, {d})"
            )
        labels = arrays.get("retained_labels_")
        if labels is None or labels.shape != (pts.shape[0],):
            got = None if labels is None else labels.shape
            raise MapFileError(
                path, f"field 'retained_labels_' has shape {got}, expected ({pts.shape[0]},)"
            )
    for name in ("counts_", "retained_labels_"):
        if name in arrays and arrays[name].dtype.kind not in "iu":
            raise MapFileError(path, f"field {name!r} must hold integers")
    for name in ("means_", "covariances_", "retained_points_"):
        if name in arrays and arrays[name].dtype.kind != "f":
            raise MapFileError(path, f"field {name!r} must hold floating-point numbers")
    for name, arr in arrays.items():
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))[0]
            where = f" (node {int(bad[0])})" if name in expected and arr.ndim >= 1 else ""
            raise MapFileError(path, f"field {name!r} holds NaN or inf{where}")
    counts = arrays["counts_"]
    if np.any(counts < 0):
        node = int(np.flatnonzero(counts < 0)[0])
        raise MapFileError(path, f"field 'counts_' is negative at node {node}")
    if "retained_labels_" in arrays:
        labels = arrays["retained_labels_"]
        if labels.size and (labels.min() < 0 or labels.max() >= k):
            raise MapFileError(path, f"field 'retained_labels_' names nodes outside 0..{k - 1}")
    cov = arrays["covariances_"]
    scale = np.maximum(1.0, np.abs(cov).max(axis=(1, 2)))
    asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2)) > 1e-9 * scale
    if np.any(asym):
        node = int(np.flatnonzero(asym)[0])
        raise MapFileError(path, f"field 'covariances_' is not symmetric at node {node}")
    lowest = np.linalg.eigvalsh(cov).min(axis=1) if k else np.zeros(0)
    bad = ~(lowest > 0.0)
    if np.any(bad):
        node = int(np.flatnonzero(bad)[0])
        raise MapFileError(
            path,
            f"field 'covariances_' is not positive-definite at node {node} "
            f"(smallest eigenvalue {float(lowest[node]):.3g})",
        )


def _check_scalars(header: dict[str, Any], path: str | Path) -> None:
    attrs = header["attributes"]
    rho = attrs.get("rho_", 0.0)
    if not isinstance(rho, int | float) or isinstance(rho, bool) or not 0.0 <= rho <= 1.0:
        raise MapFileError(path, f"field 'rho_' must be a number in [0, 1], got {rho!r}")
    epochs = attrs.get("n_epochs_", 0)
    if not isinstance(epochs, int) or isinstance(epochs, bool) or epochs < 0:
        raise MapFileError(path, f"field 'n_epochs_' must be a count, got {epochs!r}")
    nf = attrs.get("n_features_in_", header["n_features"])
    if nf != header["n_features"]:
        raise MapFileError(
            path, f"field 'n_features_in_' is {nf!r}, header says {header['n_features']}"
        )


def _check_stored_params(params: dict[str, Any], arrays: dict[str, np.ndarray], path: str) -> None:
    """Refuse stored hyper-parameters that pass the model's own rules (its constraints table,
    checked just before) but not for this map: a ``bin_size`` or an ``eps`` too small for the
    map's extent would make :meth:`~hecmap.model.HECKohonen.update` fail or overflow."""
    from hecmap.model import MAX_CELLS_ACROSS, NODE_SLACK, max_span

    pts = [arrays["means_"]]
    if "retained_points_" in arrays and arrays["retained_points_"].size:
        pts.append(arrays["retained_points_"])
    X = np.concatenate(pts)
    with np.errstate(over="ignore"):
        extent = float(np.max(np.ptp(X, axis=0))) if X.size else 0.0
    eps, bin_size = params.get("eps"), params.get("bin_size")
    if isinstance(eps, int | float) and not extent <= NODE_SLACK * max_span(float(eps)):
        raise MapFileError(
            path, f"stored eps={eps:g} is too small for a map {extent:.3g} m across; refused"
        )
    if isinstance(bin_size, int | float) and not extent / float(bin_size) < MAX_CELLS_ACROSS:
        raise MapFileError(
            path,
            f"stored bin_size={bin_size:g} m is too small for a map {extent:.3g} m across "
            f"(at most 2**40 cells); refused",
        )


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The checked JSON header of a map file (format, version, provenance, params, arrays).

    Only the header is validated; use :func:`load_map` to check the contents too.
    """
    p = Path(path)
    header, _ = _unpack(_read_bytes(p), p, header_only=True)
    return header


def decode_map(data: bytes, path: str | os.PathLike[str] = "<bytes>") -> Any:
    """A fitted model from map file bytes (``path`` only names the source in error messages)."""
    path = str(path)
    header, arrays = _unpack(data, path)
    import hecmap.model as model_module

    classes = {
        name: getattr(model_module, name)
        for name in ("HECKohonen", "EuclideanKohonen")
        if hasattr(model_module, name)
    }
    cls = classes.get(header["model"], classes.get("HECKohonen"))
    if cls is None:  # pragma: no cover - the model module always defines it
        raise MapFileError(path, "hecmap.model.HECKohonen is not available")
    params = dict(header["params"])
    if isinstance(params.get("levels"), list):  # JSON has no tuples
        params["levels"] = tuple(params["levels"])
    try:
        model = cls(**params)
        validate = getattr(model, "_validate_params", None)
        if callable(validate):
            validate()
    except (TypeError, ValueError, OverflowError) as exc:
        raise MapFileError(path, f"bad training parameters for {cls.__name__}: {exc}") from None
    explored = _explored(arrays, path)
    _check_arrays(arrays, header, path)
    _check_scalars(header, path)
    _check_stored_params(params, arrays, path)
    from hecmap.levels import LEVEL_ARRAYS, attach_levels, unpack_levels
    from hecmap.nodes import Nodes

    packed = {name: arrays.pop(name) for name in LEVEL_ARRAYS if name in arrays}
    levels = None
    if packed:
        level0 = Nodes(arrays["means_"], arrays["covariances_"], arrays["counts_"])
        try:
            levels = unpack_levels(packed, level0)
        except ValueError as exc:
            raise MapFileError(path, str(exc)) from None
    for name, value in header["attributes"].items():
        if isinstance(name, str) and name.endswith("_") and not name.startswith("_"):
            setattr(model, name, value)
    for name, arr in arrays.items():
        setattr(model, name, arr)
    model.n_features_in_ = int(header["n_features"])
    model.history_ = []
    model.explored_ = explored
    extra = header.get("extra")
    if isinstance(extra, dict) and extra.get("returns") == "carved":  # train --carve's note,
        model.returns_ = "carved"  # also in files written before the model kept it (arcs.RETURNS)
    if levels is not None:
        attach_levels(model, levels)
    return model


def _explored(arrays: dict[str, np.ndarray], path: str | Path) -> Any:
    """Take the explored-space arrays out of ``arrays``; the region, or None without them."""
    present = [name for name in _EXPLORED if name in arrays]
    if not present:
        return None
    if len(present) != len(_EXPLORED):
        missing = sorted(set(_EXPLORED) - set(present))
        raise MapFileError(path, f"explored space is incomplete: field {missing[0]!r} is missing")
    from hecmap.explored import from_arrays

    parts = [arrays.pop(name) for name in _EXPLORED]
    try:
        return from_arrays(*parts)
    except ValueError as exc:
        raise MapFileError(path, f"field 'explored_coords_': {exc}") from None


def load_map(path: str | os.PathLike[str]) -> Any:
    """Read a map file written by :func:`save_map`; returns a fitted ``HECKohonen``.

    The model is built with the stored hyper-parameters and given the stored learned attributes,
    so ``predict``, ``score_samples``, planning and localisation work at once. The training
    history (``history_``) is not stored and comes back empty.

    Raises
    ------
    MapFileError
        For a missing, truncated, corrupt, foreign or newer-version file, or contents that fail
        the checks (the message names the file and the field, and the node for covariances).
    """
    p = Path(path)
    return decode_map(_read_bytes(p), p)
