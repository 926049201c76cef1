"""EpisodeLog: the arrays of an episode, and its ``.npz`` file (written atomically,
read back with every key, shape and dtype checked)."""

from __future__ import annotations

import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.lib import format as npy_format

from handqp.errors import InvalidLogFile
from handqp.files import write_atomic_with

__all__ = ["LOG_KEYS", "OPTIONAL_LOG_KEYS", "EpisodeLog", "log_path", "read_log_arrays"]


@dataclass
class EpisodeLog:
    """Arrays over the steps of an episode (first axis: step).

    Attributes:
        t: time after each step [s].
        q, dq: joint positions [rad] and velocities [rad/s] after each step.
        tau: torque command returned by the controller [N m].
        tau_applied: torque the simulator applied for that command [N m]: the command
            clipped to the torque limits (and, under a perturbation, delayed and noisy),
            before the joint damping.
        cube_position: cube centre [m]; cube_orientation: quaternion (x, y, z, w); the
            true pose, also when a perturbed simulator observes a noisy one.
        goal: goal active at each step [m].
        reward: RRC reward of each step (of the scored cube position, see
            :func:`run_episode`).
        tip_forces: contact force on each fingertip [N], shape (steps, m, 3) (NaN where
            the observation carries no force vector).
        force_closure: the controller's measured force closure of the step's
            observation (:attr:`ForceClosure.last_closed
            <handqp.control.force_closure.ForceClosure.last_closed>`): 1 closed, 0 open,
            NaN when the grasp was not held, nothing was measured or the controller has
            no ``force_closure``.
        force_error: the largest distance between a measured and a planned tip force
            [N] (:attr:`ForceClosure.last_error
            <handqp.control.force_closure.ForceClosure.last_error>`), NaN without a plan.
        mass_estimate: the cube mass the controller planned the step with [kg]
            (``controller.outer.planning_mass``), NaN where it has no estimate.
        friction_estimate: the tip-cube friction coefficient it planned with
            (``controller.outer.planning_friction``), NaN where it has no estimate.
        cube_mass: the simulated cube's mass [kg], NaN where the simulator does not
            say.
        tip_cube_friction: the simulated tip-cube friction coefficient, NaN where the
            simulator does not say.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray
    cube_position: np.ndarray
    cube_orientation: np.ndarray
    goal: np.ndarray
    reward: np.ndarray
    tip_forces: np.ndarray
    force_closure: np.ndarray
    force_error: np.ndarray
    mass_estimate: np.ndarray
    friction_estimate: np.ndarray
    cube_mass: np.ndarray
    tip_cube_friction: np.ndarray

    @classmethod
    def allocate(cls, steps: int, nv: int, n_fingers: int) -> EpisodeLog:
        """Preallocate a log for ``steps`` steps (NaN until written)."""
        nan = np.nan
        return cls(
            t=np.full(steps, nan),
            q=np.full((steps, nv), nan),
            dq=np.full((steps, nv), nan),
            tau=np.full((steps, nv), nan),
            tau_applied=np.full((steps, nv), nan),
            cube_position=np.full((steps, 3), nan),
            cube_orientation=np.full((steps, 4), nan),
            goal=np.full((steps, 3), nan),
            reward=np.full(steps, nan),
            tip_forces=np.full((steps, n_fingers, 3), nan),
            force_closure=np.full(steps, nan),
            force_error=np.full(steps, nan),
            mass_estimate=np.full(steps, nan),
            friction_estimate=np.full(steps, nan),
            cube_mass=np.full(steps, nan),
            tip_cube_friction=np.full(steps, nan),
        )

    def truncated(self, steps: int) -> EpisodeLog:
        """The first ``steps`` entries (a copy-free view)."""
        return EpisodeLog(**{k: v[:steps] for k, v in self.__dict__.items()})

    def __len__(self) -> int:
        return len(self.t)

    def save(self, path: str | Path) -> Path:
        """Save as a compressed ``.npz`` file and return its path.

        A path without the ``.npz`` suffix gets it appended (as :func:`numpy.savez`
        does). The file is written atomically (:func:`handqp.files.write_atomic_with`).

        Raises:
            OutputError: the file cannot be written; nothing is left under its name.
        """
        path = log_path(path)
        arrays = dict(self.__dict__)
        write_atomic_with(path, lambda handle: np.savez_compressed(handle, **arrays))
        return path

    @classmethod
    def load(cls, path: str | Path) -> EpisodeLog:
        """Load a log written by :meth:`save`, checking its keys, shapes and dtypes.

        Raises:
            InvalidLogFile: the file is missing, not an ``.npz`` archive, damaged, or
                its arrays are not those of an episode log; the message names the file
                and what is wrong.
        """
        return cls(**read_log_arrays(path))


LOG_KEYS: tuple[str, ...] = tuple(EpisodeLog.__dataclass_fields__)
"""The arrays of an episode log file, in :class:`EpisodeLog`'s order."""

# The trailing shape of each array after the step axis: "nv" joints, "m" fingertips.
_LOG_SHAPES: dict[str, tuple[int | str, ...]] = {
    "t": (),
    "q": ("nv",),
    "dq": ("nv",),
    "tau": ("nv",),
    "tau_applied": ("nv",),
    "cube_position": (3,),
    "cube_orientation": (4,),
    "goal": (3,),
    "reward": (),
    "tip_forces": ("m", 3),
    "force_closure": (),
    "force_error": (),
    "mass_estimate": (),
    "friction_estimate": (),
    "cube_mass": (),
    "tip_cube_friction": (),
}

OPTIONAL_LOG_KEYS: tuple[str, ...] = (
    "force_closure",
    "force_error",
    "mass_estimate",
    "friction_estimate",
    "cube_mass",
    "tip_cube_friction",
)
"""Arrays a log file may lack (files written before they existed): NaN when absent."""


def log_path(path: str | Path) -> Path:
    """``path`` with the ``.npz`` suffix appended if it has none (numpy's rule)."""
    path = Path(path)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def read_log_arrays(path: str | Path) -> dict[str, np.ndarray]:
    """The validated arrays of an episode log file, as float64 (see :meth:`EpisodeLog.load`)."""
    path = Path(path)
    name = str(path)
    if path.is_dir():
        raise InvalidLogFile(f"episode log {name!r} is a folder, not an .npz file")
    if not path.is_file():
        raise InvalidLogFile(f"episode log {name!r} does not exist")
    if not zipfile.is_zipfile(path):
        raise InvalidLogFile(
            f"episode log {name!r} is not a complete .npz archive (another kind of file, "
            "or truncated); an episode log is what EpisodeLog.save or handqp run --log write"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            members = {
                info.filename.removesuffix(".npy"): info
                for info in archive.infolist()
                if info.filename.endswith(".npy")
            }
            missing = [k for k in LOG_KEYS if k not in members and k not in OPTIONAL_LOG_KEYS]
            unknown = sorted(set(members) - set(LOG_KEYS))
            if missing or unknown:
                raise InvalidLogFile(
                    f"episode log {name!r} is not a handqp episode log: "
                    + (f"missing {', '.join(missing)}" if missing else "")
                    + ("; " if missing and unknown else "")
                    + (f"unknown {', '.join(unknown)}" if unknown else "")
                    + f" (expected the arrays {', '.join(LOG_KEYS)})"
                )
            arrays = {k: _read_member(archive, members[k], name, k) for k in members}
            steps = arrays["t"].shape[0] if arrays["t"].ndim == 1 else 0
            for k in OPTIONAL_LOG_KEYS:
                arrays.setdefault(k, np.full(steps, np.nan))
    except InvalidLogFile:
        raise
    except (
        OSError,
        ValueError,
        EOFError,
        KeyError,
        SyntaxError,
        RuntimeError,
        NotImplementedError,
        MemoryError,
        zipfile.BadZipFile,
        zlib.error,
    ) as err:
        raise InvalidLogFile(
            f"episode log {name!r} is damaged: {type(err).__name__}: {err}"
        ) from err
    return _checked_arrays(name, arrays)


def _read_member(
    archive: zipfile.ZipFile, info: zipfile.ZipInfo, name: str, key: str
) -> np.ndarray:
    """One ``.npy`` member, after checking that its header fits the member's size."""
    with archive.open(info) as member:
        version = npy_format.read_magic(member)
        if version == (1, 0):
            shape, _, dtype = npy_format.read_array_header_1_0(member)
        elif version in ((2, 0), (3, 0)):
            shape, _, dtype = npy_format.read_array_header_2_0(member)
        else:
            raise InvalidLogFile(f"episode log {name!r}: {key} has .npy version {version}")
        if dtype.hasobject:
            raise InvalidLogFile(f"episode log {name!r}: {key} holds Python objects")
        if math.prod(shape) * dtype.itemsize > info.file_size:
            raise InvalidLogFile(
                f"episode log {name!r}: {key} claims shape {shape} of {dtype}, more data "
                "than the file holds"
            )
    with archive.open(info) as member:
        return npy_format.read_array(member, allow_pickle=False)


def _checked_arrays(name: str, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays as float64, if their dtypes and shapes are those of one log."""
    sizes: dict[str, int] = {}
    steps = arrays["t"].shape[0] if arrays["t"].ndim == 1 else -1
    out: dict[str, np.ndarray] = {}
    for k in LOG_KEYS:
        a = arrays[k]
        if a.dtype.kind not in "fiu":
            raise InvalidLogFile(
                f"episode log {name!r}: {k} has dtype {a.dtype}, expected real numbers"
            )
        expected = _LOG_SHAPES[k]
        shape = a.shape
        ok = len(shape) == 1 + len(expected) and shape[0] == steps
        if ok:
            for size, want in zip(shape[1:], expected, strict=True):
                if isinstance(want, str):
                    if sizes.setdefault(want, size) != size or size < 1:
                        ok = False
                elif size != want:
                    ok = False
        if not ok:
            wanted = ", ".join(["steps", *(str(e) for e in expected)])
            raise InvalidLogFile(
                f"episode log {name!r}: {k} has shape {shape}, expected ({wanted}) with "
                f"steps = len(t) = {steps}" + "".join(f", {s} = {v}" for s, v in sizes.items())
            )
        out[k] = a.astype(float, copy=False)
    return out
