"""The record of a simulation run: :class:`Trajectory` and, for a run that stopped early, :class:`DivergenceInfo`."""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from pictl._errors import InvalidParameterError
from pictl.checks import check_file_path
from pictl.display import cell, html_fields, log_time_axis, new_axes, repr_fields
from pictl.learning.observation import RuleState

__all__ = [
    "SimulationInterrupted","DivergenceInfo", "Trajectory"]

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

Array = NDArray[np.float64]
#: What :meth:`Trajectory.plot` draws.
QUANTITIES = ("pi", "C", "model_error")
#: Robots :meth:`Trajectory.plot` draws as thin lines (the ensemble mean is drawn thick).
MAX_ROBOT_LINES = 50


@dataclass(frozen=True)
class DivergenceInfo:
    """Why and where a run stopped early.

    Attributes
    ----------
    step : int
        The update of step ``step`` (from ``s[step]``, ``C[step]``) produced an
        unstable closed loop or a non-finite value; nothing of it was kept.
    reason : str
        Human readable cause.
    robots : tuple of int
        Indices of the robots that failed.
    last_state : ndarray, shape (K, n)
        The last finite states ``s[step]``.
    last_C : ndarray, shape (K, m, n)
        The last finite controllers ``C[step]``.
    spectral_radius : float or None
        Largest spectral radius of the true closed loop ``T + V C`` among the failed
        robots (``None`` if the failure was a non-finite value).
    """

    step: int
    reason: str
    robots: tuple[int, ...]
    last_state: Array
    last_C: Array
    spectral_radius: float | None = None

    def __str__(self) -> str:
        return f"diverged at step {self.step} (robots {list(self.robots)[:8]}): {self.reason}"


@dataclass(frozen=True)
class Trajectory:
    """Record of a simulation run (:func:`simulate`).

    Records are taken at ``times`` (step 0, every ``record_every`` steps, and the
    last step reached).

    Attributes
    ----------
    times : ndarray of int, shape (R,)
    C : ndarray, shape (R, K, m, n)
        Controllers.
    pi : ndarray, shape (R, K)
        Exact one-step PI (Eq. 16) of the true loop ``T + V C`` under the current
        ``C`` (nats).
    model_error : ndarray, shape (R, K)
        Relative error ``|[T^ V^] - [T V]|_F / |[T V]|_F`` of the world model
        (zeros when the true model is used).
    model_condition : ndarray, shape (R, K), or None
        Condition number of the RLS excitation matrix (``None`` for the true model);
        about 1e15 means ``T`` and ``V`` are not identifiable.
    states : ndarray, shape (R, K, n)
        Sampled states ``s[t]`` at the record times.
    diverged : DivergenceInfo or None
    final_C : ndarray, shape (K, m, n)
    final_state : ndarray, shape (K, n)
    steps : int
        Steps requested.
    steps_done : int
        Steps completed (``< steps`` if the run diverged).
    rule : str
        Name of the rule.
    model : str
        ``"rls"`` or ``"true"``.
    seed : int
    record_every : int
    saturate : bool
    elapsed : float
        Wall time in seconds.
    skipped : int
        Robot-updates the rule skipped (model outside its domain).
    warmup : int
        Initial steps in which only the world model learned.
    model_T, model_V, model_D : ndarray or None
        Final learned model, shapes (K, n, n), (K, n, m), (K, n, n).
    rule_state : RuleState or None
        Final state of the rule (not saved to disk).
    interrupted : bool
        The run was stopped by Ctrl-C: the record ends at the last recorded step
        (``steps_done``), see :class:`SimulationInterrupted`.
    """

    times: Array
    C: Array
    pi: Array
    model_error: Array
    model_condition: Array | None
    states: Array
    diverged: DivergenceInfo | None
    final_C: Array
    final_state: Array
    steps: int
    steps_done: int
    rule: str
    model: str
    seed: int
    record_every: int
    saturate: bool
    elapsed: float
    skipped: int = 0
    warmup: int = 0
    model_T: Array | None = None
    model_V: Array | None = None
    model_D: Array | None = None
    rule_state: RuleState | None = field(default=None, compare=False, repr=False)
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        """``True`` if the run completed without divergence."""
        return self.diverged is None

    @property
    def ensemble(self) -> int:
        """Number of robots ``K``."""
        return int(self.final_C.shape[0])

    @property
    def pi_final(self) -> Array:
        """PI at the last record, shape (K,)."""
        return self.pi[-1]

    @property
    def robot_steps_per_second(self) -> float:
        """Throughput ``K * steps_done / elapsed``."""
        return self.ensemble * self.steps_done / max(self.elapsed, 1e-12)

    def _fields(self) -> list[tuple[str, object]]:
        pi = self.pi[-1]
        err = self.model_error[-1]
        out: list[tuple[str, object]] = [
            ("rule", self.rule), ("model", self.model), ("robots", self.ensemble),
            ("steps", f"{self.steps_done}/{self.steps}"), ("pi_final mean", float(np.nanmean(pi))),
            ("pi_final min..max", f"{cell(float(np.nanmin(pi)), 4)}..{cell(float(np.nanmax(pi)), 4)}"),
            ("model_error final", float(np.nanmean(err))),
            ("diverged", "no" if self.diverged is None else str(self.diverged)),
            ("elapsed (s)", round(self.elapsed, 3)), ("robot-steps/s", float(f"{self.robot_steps_per_second:.3g}")),
        ]
        if self.interrupted:
            out.append(("interrupted", True))
        return out

    def __repr__(self) -> str:
        keep = ("rule", "model", "robots", "steps", "pi_final mean", "model_error final")
        fields: list[tuple[str, object]] = [(k.replace(" ", "_"), v) for k, v in self._fields() if k in keep]
        if self.diverged is not None:
            fields.append(("diverged_at", self.diverged.step))
        return repr_fields("Trajectory", fields)

    def _repr_html_(self) -> str:
        """Jupyter's view: rule, model, robots, steps, final PI and model error, divergence, speed."""
        return html_fields("Trajectory", self._fields())

    def plot(self, quantity: str = "pi", ax: Axes | None = None, *, robot: int = 0, log_time: bool = True,
             color: str | None = None) -> Axes:
        """Draw one quantity of the run against the learning step; imports matplotlib.

        Parameters
        ----------
        quantity : {"pi", "C", "model_error"}, default "pi"
            ``"pi"``: the exact PI of the true loop, one thin line per robot (at most
            :data:`MAX_ROBOT_LINES`) and the ensemble mean thick; ``"C"``: every entry of robot
            ``robot``'s controller; ``"model_error"``: the relative error of the learned world model
            on a log axis, drawn like the PI (a note instead when the true model was given).
        ax : matplotlib Axes, optional
            Axes to draw on (default: a new figure's).
        robot : int, default 0
            The robot whose controller ``"C"`` draws.
        log_time : bool, default True
            A logarithmic time axis (linear up to the first record): learning curves settle early.
        color : str, optional
            Colour of the PI or model-error lines.

        Returns
        -------
        matplotlib Axes
            Its ``lines`` are the curves drawn, the mean (or the single robot) last.
        """
        if not isinstance(quantity, str) or quantity not in QUANTITIES:
            raise InvalidParameterError(f"quantity must be one of {', '.join(map(repr, QUANTITIES))}, "
                                        f"got {quantity!r:.40}")
        if isinstance(robot, bool) or not isinstance(robot, int | np.integer) or not 0 <= robot < self.ensemble:
            raise InvalidParameterError(f"robot must be an integer from 0 to {self.ensemble - 1}, got {robot!r:.40}")
        ax = new_axes(ax)
        t = np.asarray(self.times, dtype=float)
        err_label = r"relative error of $[\hat T\ \hat V]$"
        if quantity == "C":
            C = np.asarray(self.C)[:, int(robot)]
            m, n = C.shape[-2:]
            for k in range(m * n):
                ax.plot(t, C[:, k // n, k % n], ls=("-", "--", ":", "-.")[(k // 10) % 4],
                        label=f"$C_{{{k // n},{k % n}}}$")
            ax.set_ylabel("controller entry" + (f" (robot {robot})" if self.ensemble > 1 else ""))
        elif quantity == "model_error" and (self.model == "true" or not np.any(self.model_error > 0)):
            ax.text(0.5, 0.5, "true model given to the rule\n(no model error)", transform=ax.transAxes,
                    ha="center", va="center")
            ax.set_ylabel(err_label)
        else:
            y = np.asarray(self.pi if quantity == "pi" else self.model_error, dtype=float)
            col = color or ("C1" if quantity == "pi" else "C2")
            if quantity == "model_error":
                y = np.where(y > 0, y, np.nan)
                ax.set_yscale("log")
            K = y.shape[1]
            for k in range(min(K, MAX_ROBOT_LINES) if K > 1 else 0):
                ax.plot(t, y[:, k], color=col, lw=0.6, alpha=0.35)
            what = "PI" if quantity == "pi" else "model error"
            ax.plot(t, np.nanmean(y, axis=1), color=col, lw=2.0, label=f"{what}, mean of {K} robots" if K > 1 else what)
            ax.set_ylabel("PI of the loop $T + VC$ (nats)" if quantity == "pi" else err_label)
        if log_time:
            log_time_axis(ax, t)
        ax.set_xlabel("learning step $t$")
        return ax

    def save(self, path: str | Path) -> Path:
        """Write the record to a ``.npz`` file (arrays plus a JSON ``meta`` entry); returns the path."""
        path = check_file_path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
        arrays: dict[str, Any] = {
            "times": self.times,
            "C": self.C,
            "pi": self.pi,
            "model_error": self.model_error,
            "states": self.states,
            "final_C": self.final_C,
            "final_state": self.final_state,
        }
        for key in ("model_condition", "model_T", "model_V", "model_D"):
            val = getattr(self, key)
            if val is not None:
                arrays[key] = val
        meta: dict[str, Any] = {
            "steps": self.steps,
            "steps_done": self.steps_done,
            "rule": self.rule,
            "model": self.model,
            "seed": self.seed,
            "record_every": self.record_every,
            "saturate": self.saturate,
            "elapsed": self.elapsed,
            "skipped": self.skipped,
            "warmup": self.warmup,
            "interrupted": self.interrupted,
            "diverged": None,
        }
        if self.diverged is not None:
            d = self.diverged
            meta["diverged"] = {
                "step": d.step,
                "reason": d.reason,
                "robots": list(d.robots),
                "spectral_radius": d.spectral_radius,
            }
            arrays["diverged_last_state"] = d.last_state
            arrays["diverged_last_C"] = d.last_C
        arrays["meta"] = np.array(json.dumps(meta))
        try:
            np.savez(path, **arrays)
        except OSError as exc:
            raise InvalidParameterError(f"path: cannot write the trajectory to {str(path)!r}: {exc}") from None
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a record written by :meth:`save`.

        Raises
        ------
        InvalidParameterError
            ``path`` is not a file name, or the file cannot be read, is empty, is not an
            ``.npz`` archive, or lacks an entry or holds one of the wrong type or shape (the
            message says which).
        """
        path = check_file_path(path)
        try:
            return cls._load(path)
        except (OSError, EOFError, zipfile.BadZipFile, ValueError, KeyError, TypeError) as exc:
            raise InvalidParameterError(
                f"path: {str(path)!r} is not a trajectory file written by Trajectory.save ({type(exc).__name__}: {exc})"
            ) from None

    @classmethod
    def _load(cls, path: Path) -> Trajectory:
        with open(path, "rb") as fh:  # our handle: np.load leaks its own when the zip archive is corrupt
            loaded = np.load(fh, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise ValueError("it holds a single array (.npy), not an .npz archive")
            with loaded as z:
                meta = json.loads(str(z["meta"]))
                get = {k: z[k] for k in z.files if k != "meta"}
        if not isinstance(meta, dict):
            raise ValueError(f"meta must be a JSON object, got {type(meta).__name__}")
        _check_arrays(get, meta)
        div = None
        if meta["diverged"] is not None:
            d = meta["diverged"]
            div = DivergenceInfo(
                int(d["step"]),
                str(d["reason"]),
                tuple(int(i) for i in d["robots"]),
                get["diverged_last_state"],
                get["diverged_last_C"],
                d["spectral_radius"],
            )
        return cls(
            times=get["times"],
            C=get["C"],
            pi=get["pi"],
            model_error=get["model_error"],
            model_condition=get.get("model_condition"),
            states=get["states"],
            diverged=div,
            final_C=get["final_C"],
            final_state=get["final_state"],
            steps=int(meta["steps"]),
            steps_done=int(meta["steps_done"]),
            rule=str(meta["rule"]),
            model=str(meta["model"]),
            seed=int(meta["seed"]),
            record_every=int(meta["record_every"]),
            saturate=bool(meta["saturate"]),
            elapsed=float(meta["elapsed"]),
            skipped=int(meta["skipped"]),
            warmup=int(meta["warmup"]),
            interrupted=bool(meta.get("interrupted", False)),
            model_T=get.get("model_T"),
            model_V=get.get("model_V"),
            model_D=get.get("model_D"),
        )



def _array(get: dict[str, Any], key: str, shape: tuple[int | None, ...], kinds: str = "iuf") -> NDArray[Any]:
    """Entry ``key`` of a loaded archive: a real array (dtype kind in ``kinds``) of ``shape`` (None: any size)."""
    a = get[key]
    want = "(" + ", ".join("any" if d is None else str(d) for d in shape) + ")"
    if not isinstance(a, np.ndarray) or a.dtype.kind not in kinds:
        raise ValueError(f"{key} must be a real numeric array of shape {want}, got dtype {getattr(a, 'dtype', '?')}")
    if a.ndim != len(shape) or any(d is not None and d != k for d, k in zip(shape, a.shape, strict=True)):
        raise ValueError(f"{key} must have shape {want}, got {a.shape}")
    return a


def _check_arrays(get: dict[str, Any], meta: dict[str, Any]) -> None:
    """Shapes and dtypes of a loaded record agree with each other (``R`` records, ``K`` robots, ``m x n``)."""
    R = _array(get, "times", (None,), "iu").shape[0]
    K, m, n = _array(get, "final_C", (None, None, None)).shape
    if R < 1 or K < 1 or m < 1 or n < 1:
        raise ValueError(f"times and final_C must be non-empty, got {R} record(s) and final_C of shape {(K, m, n)}")
    _array(get, "C", (R, K, m, n))
    _array(get, "pi", (R, K))
    _array(get, "model_error", (R, K))
    _array(get, "states", (R, K, n))
    _array(get, "final_state", (K, n))
    optional = {"model_condition": (R, K), "model_T": (K, n, n), "model_V": (K, n, m), "model_D": (K, n, n)}
    for key, shape in optional.items():
        if key in get:
            _array(get, key, shape)
    if meta.get("diverged") is not None:
        _array(get, "diverged_last_state", (K, n))
        _array(get, "diverged_last_C", (K, m, n))


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`pictl.learning.simulate`, carrying what was recorded until then.

    A :class:`KeyboardInterrupt`, so it stops a design script as Ctrl-C does; a caller that
    wants to keep the partial run catches it and reads :attr:`trajectory` (marked
    ``interrupted``, ending at the last recorded step).
    """

    def __init__(self, trajectory: Trajectory) -> None:
        super().__init__(f"interrupted after {trajectory.steps_done} of {trajectory.steps} steps")
        self.trajectory = trajectory

