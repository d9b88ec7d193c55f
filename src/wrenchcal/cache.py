"""On-disk cache of configuration pools and of the Jacobian blocks computed from them.

Every ``select``, ``plan``, ``identifiability`` and ``calibrate`` draws a pool of
the robot's workspace (40,000 configurations for the MedRUE) and evaluates the
wrench Jacobian over it; for one robot, pool size and seed the result is always
the same. This module keeps those results in the user's cache folder so that a
second command reads them back instead (README, "The cache").

Folder
    ``$WRENCHCAL_CACHE`` if set, else ``platformdirs.user_cache_dir("wrenchcal")``
    (``~/.cache/wrenchcal`` on Linux). ``WRENCHCAL_NO_CACHE=1`` or a command's
    ``--no-cache`` (:func:`set_enabled`) bypasses it: nothing is read or written.
Key
    sha256 over a canonical description of everything an entry depends on: the
    cache format (:data:`CACHE_FORMAT`), ``wrenchcal.__version__``, the bytes of
    the package's own source and data files (a changed model never reads an old
    entry), the entry kind, the robot (its name, parameter names and nominal
    values, and every attribute of the loaded robot object: what its robot file,
    URDF or built-in data said), the generator's state and the settings.
Entries
    ``<kind>-<key>.npz``: plain arrays (numbers and fixed-width text, never an
    object array or a pickle), plus ``_sha256``, the digest of all the others
    (names, dtypes, shapes, bytes), checked on every load with
    ``np.load(..., allow_pickle=False)``. An entry is written to a temporary file
    in the folder and renamed into place (``os.replace``), so a reader sees a
    whole entry or none, and two processes filling the same entry at once both
    succeed (the second rename replaces the first with the same bytes).
Failures
    An entry that does not load or verify (truncated, corrupted, an older layout)
    is deleted and rebuilt, with one line on stderr. A folder that cannot be
    created or written never fails a command: one line on stderr, and the command
    goes on without the cache.
Size
    After each write the least recently used entries (a hit counts as a use) are
    deleted while the folder holds more than :data:`MAX_CACHE_BYTES` (2 GiB).

A hit returns exactly the arrays a miss computes (float64 bytes), so every
command writes the same files with and without the cache, and a generator passed
to :func:`make_pools` is left in the state the sampling would have left it in.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import struct
import sys
import tempfile
import zipfile
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from wrenchcal.identifiability import IdentifiabilityResult
    from wrenchcal.jacobian import ScaledBlocks
    from wrenchcal.robots.base import Robot
    from wrenchcal.workspace import ConfigurationPool, Progress

Array = NDArray[np.float64]
Arrays = dict[str, np.ndarray]

#: Version of the entries' layout; part of every key (raise it when the layout changes).
CACHE_FORMAT = 1
#: Most bytes the entries may take together: after each write the least recently used go (a MedRUE pool of 40,000 needs about 60 MB).
MAX_CACHE_BYTES = 2 * 2**30
#: Environment variable naming the cache folder.
ENV_FOLDER = "WRENCHCAL_CACHE"
#: Environment variable that bypasses the cache when set to anything but "", "0", "false" or "no".
ENV_DISABLE = "WRENCHCAL_NO_CACHE"

_DIGEST = "_sha256"
_META = "_meta"

#: Set by :func:`set_enabled` (a command's ``--no-cache``); None follows the environment.
_enabled_override: bool | None = None
#: Folders already reported as unwritable in this process (one line each).
_reported_folders: set[str] = set()


class Uncacheable(Exception):
    """An argument has no canonical description (a function, an object without plain data): compute without the cache."""


def set_enabled(enabled: bool | None) -> None:
    """Turn the cache off (False) or on (True) for this process; None follows ``WRENCHCAL_NO_CACHE``."""
    global _enabled_override
    _enabled_override = enabled


def enabled() -> bool:
    """Whether entries are read and written: :func:`set_enabled`, else ``WRENCHCAL_NO_CACHE``."""
    if _enabled_override is not None:
        return _enabled_override
    return os.environ.get(ENV_DISABLE, "").strip().lower() in ("", "0", "false", "no")


def cache_folder() -> Path:
    """The cache folder: ``$WRENCHCAL_CACHE``, else the platform's user cache folder for wrenchcal."""
    folder = os.environ.get(ENV_FOLDER, "")
    if folder:
        return Path(folder).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("wrenchcal", appauthor=False))


def _note(line: str) -> None:
    """One line on stderr, as the command line writes its notes."""
    sys.stderr.write(f"wrenchcal: {line}\n")
    sys.stderr.flush()


# --- keys ---------------------------------------------------------------------------------------


def _feed(h: Any, value: object, stack: tuple[int, ...] = ()) -> None:
    """Add a canonical, type-tagged encoding of ``value`` to the hash ``h``.

    Plain data only: None, bool, int, float, str, bytes, paths, numpy arrays
    (numeric or text) and scalars, tuples, lists, dicts, sets of those, and
    dataclasses or objects whose attributes are (class name + attributes, sorted).

    Raises
    ------
    Uncacheable
        For anything else (a function, an object array, a cycle).
    """

    def tag(label: str, payload: bytes = b"") -> None:
        h.update(label.encode() + b":" + str(len(payload)).encode() + b":" + payload)

    if value is None or isinstance(value, bool):
        tag("const", repr(value).encode())
    elif isinstance(value, int):
        tag("int", str(value).encode())
    elif isinstance(value, float):
        tag("float", struct.pack("<d", value))
    elif isinstance(value, str):
        tag("str", value.encode("utf-8", "surrogatepass"))
    elif isinstance(value, bytes):
        tag("bytes", value)
    elif isinstance(value, os.PathLike):
        tag("path", os.fspath(value).encode("utf-8", "surrogatepass"))
    elif isinstance(value, (np.ndarray, np.generic)):
        array = np.asarray(value)
        if array.dtype.hasobject:
            raise Uncacheable("object array")
        tag("ndarray", f"{array.dtype.str}{array.shape}".encode())
        h.update(np.ascontiguousarray(array).data)  # the buffer itself: no copy of a 50 MB block array
    elif id(value) in stack:
        raise Uncacheable("a cycle")
    elif isinstance(value, (tuple, list)):
        tag(type(value).__name__, str(len(value)).encode())
        for item in value:
            _feed(h, item, stack + (id(value),))
    elif isinstance(value, (set, frozenset)):
        _feed(h, sorted(value, key=repr), stack + (id(value),))
    elif isinstance(value, dict):
        tag("dict", str(len(value)).encode())
        for key in sorted(value, key=repr):
            _feed(h, key, stack + (id(value),))
            _feed(h, value[key], stack + (id(value),))
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        tag("dataclass", f"{type(value).__module__}.{type(value).__qualname__}".encode())
        _feed(h, {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}, stack + (id(value),))
    elif hasattr(value, "__dict__") and not callable(value) and not isinstance(value, type):
        tag("object", f"{type(value).__module__}.{type(value).__qualname__}".encode())
        _feed(h, dict(vars(value)), stack + (id(value),))
    else:
        raise Uncacheable(f"no canonical description of a {type(value).__name__}")


@lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """sha256 of the package's source and data files (relative path and bytes, sorted): the code an entry came from."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(p for suffix in ("*.py", "*.toml", "*.json") for p in root.rglob(suffix) if "__pycache__" not in p.parts):
        _feed(h, path.relative_to(root).as_posix())
        _feed(h, path.read_bytes())
    return h.hexdigest()


def entry_key(kind: str, robot: Robot | None, settings: Mapping[str, object]) -> str:
    """The key of an entry: sha256 (hex) over everything it depends on (module docstring, "Key").

    Parameters
    ----------
    kind : str
        What the entry holds (``"pools"``, ``"analysis"``, ``"recording-blocks"``, ``"selection"``, …).
    robot : Robot or None
        The robot; its name, parameters and loaded state enter the key (None: an
        entry that depends on its settings alone, such as arrays given whole).
    settings : mapping of str to plain data
        Everything else the entry depends on (sizes, generator state, arrays).

    Raises
    ------
    Uncacheable
        If the robot or a setting has no canonical description.
    """
    from wrenchcal import __version__

    h = hashlib.sha256()
    _feed(h, ("wrenchcal-cache", CACHE_FORMAT, __version__, source_fingerprint(), kind))
    if robot is not None:
        _feed(h, (robot.name, tuple(robot.params.names), np.asarray(robot.params.nominal, dtype=np.float64)))
    _feed(h, robot)
    _feed(h, dict(settings))
    return h.hexdigest()


# --- entries ------------------------------------------------------------------------------------


def _arrays_digest(arrays: Mapping[str, np.ndarray]) -> bytes:
    h = hashlib.sha256()
    for name in sorted(arrays):
        if name != _DIGEST:
            _feed(h, name)
            _feed(h, arrays[name])
    return h.digest()


def entry_path(kind: str, key: str) -> Path:
    """Where the entry ``kind``/``key`` lives in :func:`cache_folder`."""
    return cache_folder() / f"{kind}-{key}.npz"


def load_entry(kind: str, key: str) -> Arrays | None:
    """The arrays of an entry, or None on a miss.

    An entry that exists but does not load or verify is deleted (one line on
    stderr, "… was corrupt; rebuilt") and counts as a miss.
    """
    path = entry_path(kind, key)
    try:
        with np.load(path, allow_pickle=False) as stored:
            arrays = {name: stored[name] for name in stored.files}
    except FileNotFoundError:
        return None
    except PermissionError:
        return None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        _discard(path, f"{type(exc).__name__}: {exc}".splitlines()[0][:80])
        return None
    digest = arrays.pop(_DIGEST, None)
    if digest is None or digest.dtype != np.uint8 or digest.tobytes() != _arrays_digest(arrays):
        _discard(path, "checksum mismatch")
        return None
    try:
        meta = json.loads(str(arrays.pop(_META)))
    except (KeyError, ValueError):
        _discard(path, "no description")
        return None
    if meta.get("format") != CACHE_FORMAT or meta.get("key") != key:
        _discard(path, "another entry's content")
        return None
    return arrays


def _discard(path: Path, reason: str) -> None:
    """Delete a bad entry (if it can be) and say so in one line."""
    try:
        path.unlink()
    except OSError:
        pass
    _note(f"cache entry {path} was corrupt ({reason}); rebuilt")


def store_entry(kind: str, key: str, arrays: Mapping[str, np.ndarray], description: Mapping[str, object] | None = None) -> None:
    """Write an entry atomically (temporary file in the folder, then ``os.replace``).

    Never raises for an unwritable folder: one line on stderr (once per folder and
    process) and the entry is not kept.

    Raises
    ------
    ValueError
        If an array is an object array (the cache holds no pickles).
    """
    contents = {name: np.asarray(value) for name, value in arrays.items()}
    if any(a.dtype.hasobject for a in contents.values()):
        raise ValueError("cache entries hold no object arrays")
    contents[_META] = np.array(json.dumps({"format": CACHE_FORMAT, "kind": kind, "key": key} | dict(description or {}), sort_keys=True))
    contents[_DIGEST] = np.frombuffer(_arrays_digest(contents), dtype=np.uint8)
    path = entry_path(kind, key)
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(handle, "wb") as stream, zipfile.ZipFile(stream, "w", zipfile.ZIP_STORED) as archive:
            for name, array in contents.items():  # what np.savez writes, with pickles refused on every numpy
                with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, array, allow_pickle=False)
        os.replace(tmp, path)
        tmp = None
        _prune(path.parent, keep=path)
    except OSError as exc:
        folder = str(path.parent)
        if folder not in _reported_folders:
            _reported_folders.add(folder)
            _note(f"cache folder {folder} is not writable ({exc.strerror or exc}); going on without the cache (set {ENV_FOLDER} or use --no-cache)")
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def _prune(folder: Path, keep: Path) -> None:
    """Delete the least recently used entries (oldest modification time) until the folder holds at most :data:`MAX_CACHE_BYTES`."""
    sizes: list[tuple[float, int, Path]] = []
    for path in folder.glob("*.npz"):
        try:
            status = path.stat()
        except OSError:  # deleted by another process meanwhile
            continue
        sizes.append((status.st_mtime, status.st_size, path))
    total = sum(size for _, size, _ in sizes)
    for _, size, path in sorted(sizes):
        if total <= MAX_CACHE_BYTES:
            break
        if path != keep:
            try:
                path.unlink()
            except OSError:
                continue
            total -= size


def _mark_used(kind: str, key: str) -> None:
    """A hit counts as a use: the entry's modification time becomes now (the least recently used are pruned first)."""
    try:
        os.utime(entry_path(kind, key))
    except OSError:
        pass


def cached(kind: str, robot: Robot | None, settings: Mapping[str, object], compute: Callable[[], Arrays], description: Mapping[str, object] | None = None) -> Arrays:
    """The arrays of ``compute()``, read from the cache when an entry for the same key exists.

    With the cache off (:func:`enabled`) or arguments without a canonical
    description (:class:`Uncacheable`), ``compute()`` is simply called.
    """
    if not enabled():
        return compute()
    try:
        key = entry_key(kind, robot, settings)
    except Uncacheable:
        return compute()
    hit = load_entry(kind, key)
    if hit is not None:
        _mark_used(kind, key)
        return hit
    arrays = compute()
    store_entry(kind, key, arrays, description)
    return arrays


# --- what is cached -----------------------------------------------------------------------------


def _generator_state(rng: np.random.Generator) -> str:
    """The generator's full state as canonical JSON (arrays as lists)."""

    def plain(node: Any) -> Any:
        if isinstance(node, dict):
            return {k: plain(v) for k, v in node.items()}
        if isinstance(node, np.ndarray):
            return {"ndarray": node.tolist(), "dtype": node.dtype.str}
        if isinstance(node, np.generic):
            return node.item()
        return node

    return json.dumps(plain(rng.bit_generator.state), sort_keys=True)


def _restore_generator(rng: np.random.Generator, state_json: str) -> None:
    def numpy(node: Any) -> Any:
        if isinstance(node, dict):
            if set(node) == {"ndarray", "dtype"}:
                return np.array(node["ndarray"], dtype=node["dtype"])
            return {k: numpy(v) for k, v in node.items()}
        return node

    rng.bit_generator.state = numpy(json.loads(state_json))


_POOL_FIELDS = ("q", "position", "orientation", "layer")


def _pool_arrays(prefix: str, pool: ConfigurationPool) -> Arrays:
    arrays: Arrays = {f"{prefix}_{name}": getattr(pool, name) for name in _POOL_FIELDS}
    arrays[f"{prefix}_name"] = np.array(pool.name)
    arrays[f"{prefix}_dropped_positions"] = np.array(pool.dropped_positions, dtype=np.int64)
    return arrays


def _pool_from(prefix: str, arrays: Arrays) -> ConfigurationPool:
    from wrenchcal.workspace import ConfigurationPool

    return ConfigurationPool(
        name=str(arrays[f"{prefix}_name"]),
        q=arrays[f"{prefix}_q"],
        position=arrays[f"{prefix}_position"],
        orientation=arrays[f"{prefix}_orientation"],
        layer=arrays[f"{prefix}_layer"],
        dropped_positions=int(arrays[f"{prefix}_dropped_positions"]),
    )


def make_pools(robot: Robot, pool_size: int | None, rng: np.random.Generator, progress: Progress | None = None) -> tuple[ConfigurationPool, ConfigurationPool]:
    """:func:`wrenchcal.workspace.make_pools`, cached: Ω and Ω_t for ``pool_size`` and the generator's state.

    The same arrays as the uncached call, and ``rng`` is left in the state the
    sampling leaves it in (the entry stores it). ``progress`` is called only when
    the pools are sampled.

    Parameters
    ----------
    robot : Robot
    pool_size : int or None
        Configurations of Ω (None: the robot's workspace data).
    rng : numpy.random.Generator
        The generator the pools are drawn from; its state is part of the key.
    progress : callable(done, total), optional

    Returns
    -------
    (ConfigurationPool, ConfigurationPool)
        Ω (``q`` of shape (N, n_joints), SI) and Ω_t.
    """
    from wrenchcal.workspace import make_pools as sample_pools

    sampled = False

    def compute() -> Arrays:
        nonlocal sampled
        sampled = True
        whole, target = sample_pools(robot, pool_size, rng, progress)
        return _pool_arrays("whole", whole) | _pool_arrays("target", target) | {"rng_after": np.array(_generator_state(rng))}

    arrays = cached("pools", robot, {"pool_size": pool_size, "rng": _generator_state(rng)}, compute, {"robot": robot.name, "pool_size": pool_size})
    if not sampled:  # read from the cache: move the generator on as the sampling would have
        _restore_generator(rng, str(arrays["rng_after"]))
    return _pool_from("whole", arrays), _pool_from("target", arrays)


def _identifiability_arrays(ident: IdentifiabilityResult, names: tuple[str, ...]) -> Arrays:
    return {
        "ident_names": np.array(names),
        "ident_identifiable": np.array(ident.identifiable, dtype=np.int64),
        "ident_eliminated_index": np.array([e.index for e in ident.eliminated], dtype=np.int64),
        "ident_eliminated_reason": np.array([e.reason for e in ident.eliminated], dtype=str),
        "ident_eliminated_condition": np.array([e.condition_after for e in ident.eliminated], dtype=np.float64),
        "ident_rank": np.array(ident.rank, dtype=np.int64),
        "ident_condition": np.array([ident.condition_before, ident.condition_after], dtype=np.float64),
        "ident_singular_values": ident.singular_values,
        "ident_scale": ident.scale,
    }


def _identifiability_from(arrays: Arrays) -> IdentifiabilityResult:
    from wrenchcal.identifiability import Elimination, IdentifiabilityResult

    names = tuple(str(n) for n in arrays["ident_names"])
    identifiable = tuple(int(k) for k in arrays["ident_identifiable"])
    eliminated = tuple(
        Elimination(names[int(k)], int(k), str(reason), float(condition))
        for k, reason, condition in zip(arrays["ident_eliminated_index"], arrays["ident_eliminated_reason"], arrays["ident_eliminated_condition"])
    )
    before, after = (float(v) for v in arrays["ident_condition"])
    return IdentifiabilityResult(
        identifiable=identifiable,
        identifiable_names=tuple(names[k] for k in identifiable),
        eliminated=eliminated,
        rank=int(arrays["ident_rank"]),
        condition_before=before,
        condition_after=after,
        singular_values=arrays["ident_singular_values"],
        scale=arrays["ident_scale"],
    )


def analyse_pool(robot: Robot, whole: ConfigurationPool, progress: Callable[[int, int], None] | None = None) -> tuple[IdentifiabilityResult, ScaledBlocks]:
    """:func:`wrenchcal.jacobian.analyse_pool`, cached on the pool's configurations.

    Returns
    -------
    IdentifiabilityResult
        Of the wrench Jacobian over Ω at nominal parameters.
    ScaledBlocks
        ``blocks`` (N, 6, m), ``free`` (m,), ``scale`` (m,) for DETMAX.
    """
    from wrenchcal.jacobian import ScaledBlocks
    from wrenchcal.jacobian import analyse_pool as analyse

    def compute() -> Arrays:
        ident, blocks = analyse(robot, whole, progress)
        return _identifiability_arrays(ident, tuple(robot.params.names)) | {"blocks": blocks.blocks, "free": blocks.free, "scale": blocks.scale}

    arrays = cached("analysis", robot, {"q": whole.q}, compute, {"robot": robot.name, "configurations": len(whole)})
    free = arrays["free"].astype(np.intp, copy=False)
    return _identifiability_from(arrays), ScaledBlocks(arrays["blocks"], free, arrays["scale"])


def recording_blocks(robot: Robot, q: Array, free: NDArray[np.intp]) -> Array:
    """The scaled blocks a plan is chosen on, cached: the ``(p, bias)`` Jacobian at nominal, zero bias, on ``free``.

    Parameters
    ----------
    robot : Robot
    q : ndarray, shape (N, n_joints)
        The pool, SI.
    free : ndarray of int, shape (k,)
        Entries of ``(p, bias)`` (:func:`wrenchcal.calibrate.select_parameters`).

    Returns
    -------
    ndarray, shape (N, 6, k)
        :func:`wrenchcal.jacobian.scaled_blocks` of
        :func:`wrenchcal.calibrate.augmented_predictor`'s Jacobian
        (:func:`wrenchcal.calibrate.nominal_augmented_jacobian`); float32 from
        :func:`wrenchcal.jacobian.chunked_scaled_blocks` for a pool of more than
        :data:`wrenchcal.jacobian.LARGE_POOL` configurations.
    """
    return recording_scaled_blocks(robot, q, free).blocks


def recording_scaled_blocks(robot: Robot, q: Array, free: NDArray[np.intp]) -> ScaledBlocks:
    """:func:`recording_blocks` with their ``free`` and column scale (index I's weight needs the scale), cached.

    A pool of more than :data:`wrenchcal.jacobian.LARGE_POOL` configurations gets float32
    blocks, computed a chunk at a time (:func:`wrenchcal.jacobian.chunked_scaled_blocks`),
    as :func:`analyse_pool`'s are.
    """
    from wrenchcal.jacobian import ScaledBlocks

    def compute() -> Arrays:
        from wrenchcal.calibrate import nominal_augmented_jacobian
        from wrenchcal.jacobian import LARGE_POOL, chunked_scaled_blocks, scaled_blocks

        if len(q) > LARGE_POOL:  # float32 blocks, a chunk at a time: a float64 Jacobian of 10⁶ UR5e poses alone is 2.2 GB
            scaled = chunked_scaled_blocks(lambda part: nominal_augmented_jacobian(robot, part), q, free)
        else:
            scaled = scaled_blocks(nominal_augmented_jacobian(robot, q), free)
        return {"blocks": scaled.blocks, "scale": scaled.scale}

    free_ints = np.asarray(free, dtype=np.int64)
    arrays = cached("recording-blocks", robot, {"q": q, "free": free_ints}, compute, {"robot": robot.name, "configurations": len(q), "parameters": int(free_ints.size)})
    return ScaledBlocks(arrays["blocks"], free_ints.astype(np.intp, copy=False), arrays["scale"])


__all__ = [
    "CACHE_FORMAT",
    "ENV_DISABLE",
    "ENV_FOLDER",
    "MAX_CACHE_BYTES",
    "Uncacheable",
    "analyse_pool",
    "cache_folder",
    "cached",
    "enabled",
    "entry_key",
    "entry_path",
    "load_entry",
    "make_pools",
    "recording_blocks",
    "recording_scaled_blocks",
    "set_enabled",
    "source_fingerprint",
    "store_entry",
]


def greedy_order(blocks: np.ndarray, n: int) -> NDArray[np.intp]:
    """:func:`wrenchcal.design.greedy_order` (default settings), kept in the cache under the blocks' bytes.

    DETMAX's greedy start costs about as much as the exchanges after it (MedRUE,
    40,000 candidates, n = 100: about 0.7 of 1.2 s), and depends on the blocks
    alone: a command run again on the same blocks starts from the kept order
    (:func:`wrenchcal.design.select_configurations`' ``start_indices``) and
    chooses the same design. The greedy choices do not depend on ``n`` (each step
    is the argmax given the earlier ones), so the order for ``n`` is the first
    ``n`` of any longer one: one entry per blocks keeps the longest order
    computed, and serves every shorter ``n`` (``plan --target-accuracy`` runs
    DETMAX for many). The key hashes the blocks themselves (sha256, about 40 ms
    for 50 MB), so blocks weighted for another noise or sample count, or of
    another pool, never share an entry.

    Raises
    ------
    ValueError
        As :func:`wrenchcal.design.greedy_order` (bad blocks or ``n``).
    """
    from wrenchcal.design import DetmaxSettings
    from wrenchcal.design import greedy_order as compute_order

    settings = DetmaxSettings()
    if not enabled():
        return compute_order(blocks, n, settings)
    try:
        key = entry_key("greedy", None, {"blocks": np.asarray(blocks), "ridge": settings.ridge})
    except Uncacheable:
        return compute_order(blocks, n, settings)
    hit = load_entry("greedy", key)
    if hit is not None and isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 1 <= n <= hit["order"].shape[0]:
        _mark_used("greedy", key)
        return hit["order"][:n].astype(np.intp)
    order = compute_order(blocks, n, settings)
    if hit is None or order.shape[0] > hit["order"].shape[0]:
        store_entry("greedy", key, {"order": order.astype(np.int64)})
    return order
