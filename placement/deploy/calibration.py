"""Calibration of real sensors to the model's body frame, the way sparse-IMU systems do it.

Two rotations separate a sensor's reading from what the model was trained on:

- **global to model** (``R_MG``): the recording's global frame (a vendor's, z up, any
  heading) against the model's (y up, the body facing +z).  A *reference* sensor held for a
  few seconds with its axes along the body's (x to the body's left, y up, z forward) gives
  it: ``R_MG = R_GR^T``.  Without one, the recording's ``up`` axis is turned to y and its
  heading is kept: the subject must then have faced the recording axis that turn takes to
  the model's +z (:func:`forward_axis` names it).  That assumption is checked where it can
  be (:func:`arm_heading`): in a T-pose the arms lie along the body's left-right axis, so
  arm sensors strapped with their x along the bone, as the mounting sheet asks, show which
  way the subject faced.  A heading that disagrees is refused, not folded into the
  mountings; ``heading="arms"`` takes the arm sensors' heading instead.
- **sensor to segment**: how each sensor sits on its segment.  In a T-pose (or N-pose: arms
  at the sides) held for a few seconds every segment's rotation is known, so each sensor's
  mounting is
  ``R_S = (R_MG R_GS)^T M``, with ``M`` the orientation the model's sensor has in that pose
  (in the T-pose: the identity at a joint site, the skin's frame at a surface site).

Afterwards a reading ``(R_GS, a_G)`` becomes the model's ``(R_MG R_GS R_S, R_MG a_G - b)``,
``b`` the acceleration the sensor still showed in the T-pose (its offset).  A calibration
recording in which the subject moved is refused, naming the sensor and how much it moved.

**Heading reset.**  Sensors without a magnetometer (or near steel) drift about the vertical
over a session, and a subject may start facing another way.  Standing still and facing
forward for a second, :func:`reset_heading` turns ``R_MG`` about the model's vertical so that
the trunk's sensor (the one nearest the root that is not on an arm) faces as it does at rest,
keeping every sensor's mounting.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from placement.core.errors import InputError
from placement.core.io import atomic_write_text
from placement.deploy.recording import Recording

#: largest rotation (deg, rms about the mean) and acceleration (m/s^2, rms) of a held pose
STILL_DEG, STILL_ACC = 3.0, 0.6
#: the calibration poses: local joint rotations (axis, degrees) away from the rest T-pose.
#: N-pose: arms hanging at the sides, palms towards the thighs (each upper arm turned
#: 90 degrees down about the body's front-back axis).
POSES: dict[str, dict[str, tuple[str, float]]] = {
    "tpose": {},
    "npose": {"left_shoulder": ("z", -90.0), "right_shoulder": ("z", 90.0)},
}


def pose_rotations(pose: str) -> np.ndarray:
    """Local joint rotations (24, 3, 3) of a calibration pose."""
    from placement.core.sites import JOINT_NAMES

    if pose not in POSES:
        raise InputError(f"unknown calibration pose {pose!r}; use one of {', '.join(POSES)}")
    out = np.tile(np.eye(3), (24, 1, 1))
    for joint, (axis, degrees) in POSES[pose].items():
        out[JOINT_NAMES.index(joint)] = Rotation.from_euler(axis, degrees, degrees=True).as_matrix()
    return out


@dataclass
class Calibration:
    """Per-sensor mounting and offsets, and the global-to-model rotation.

    Parameters
    ----------
    sites : list of str
    global_to_model : list (3, 3)
    sensor_to_segment : list (S, 3, 3)
        ``R_S`` of each sensor, in ``sites`` order.
    acc_offset : list (S, 3)
        Model-frame acceleration each sensor read while held still, m/s^2.
    pose : str
    heading : str
        Where ``global_to_model``'s heading came from, in words (a reference sensor, the
        recording's axes, checked or not, or the arm sensors).
    mounting : str
        The bundle's :meth:`~placement.deploy.bundle.Bundle.mounting_key` it was made for
        (empty in calibrations that predate it: then only the sites are checked).
    """

    sites: list[str]
    global_to_model: list
    sensor_to_segment: list
    acc_offset: list
    pose: str = "tpose"
    heading: str = ""
    mounting: str = ""

    def check_bundle(self, bundle, path: str | Path = "the calibration") -> None:
        """Refuse a calibration made for another placement than ``bundle``'s, naming both."""
        ours = bundle.mounting_key()
        if list(self.sites) != list(bundle.sites) or (self.mounting and self.mounting != ours):
            raise InputError(
                f"{path} was made for another placement (sites {','.join(self.sites)}, "
                f"mounting {self.mounting or 'not recorded'}) than {bundle.folder or 'the bundle'}"
                f" (sites {','.join(bundle.sites)}, mounting {ours}): calibrate the sensors "
                f"for this bundle with `imuopt calibrate`"
            )

    def apply(self, rec: Recording) -> tuple[np.ndarray, np.ndarray]:
        """The model's orientation (T, S, 3, 3) and acceleration (T, S, 3) of a recording."""
        if tuple(rec.sensors) != tuple(self.sites):
            raise InputError(
                f"the calibration is for sites {self.sites}; the recording has {list(rec.sensors)}"
            )
        r_mg = np.asarray(self.global_to_model)
        r_s = np.asarray(self.sensor_to_segment)
        ori = np.einsum("ij,tsjk,skl->tsil", r_mg, rec.orientation, r_s)
        acc = np.einsum("ij,tsj->tsi", r_mg, rec.acceleration) - np.asarray(self.acc_offset)
        return ori, acc

    def save(self, path: str | Path) -> Path:
        return atomic_write_text(path, json.dumps(asdict(self), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """A calibration written by :meth:`save`, its fields checked: the sites, a finite
        rotation (3, 3), one finite rotation (3, 3) and offset (3,) per site, a known pose."""
        p = Path(path)
        if not p.is_file():
            raise InputError(f"no calibration at {str(p)!r}: `imuopt calibrate` writes one")
        try:
            cal = cls(**json.loads(p.read_text()))
        except (json.JSONDecodeError, TypeError) as exc:
            raise InputError(f"{p} is not a calibration ({exc})") from None
        cal._check(p)
        return cal

    def _check(self, p: Path) -> None:
        def bad(field: str, problem: str) -> InputError:
            return InputError(f"{p}: {field} {problem}; calibrate again with `imuopt calibrate`")

        if not isinstance(self.sites, list) or not all(isinstance(s, str) for s in self.sites):
            raise bad("sites", "must be a list of site names")
        n = len(self.sites)
        for field, shape in (("global_to_model", (3, 3)), ("sensor_to_segment", (n, 3, 3)),
                             ("acc_offset", (n, 3))):  # fmt: skip
            try:
                value = np.asarray(getattr(self, field), dtype=np.float64)
            except (TypeError, ValueError):
                raise bad(field, "must be a nested list of numbers") from None
            if value.shape != shape:
                raise bad(field, f"has shape {value.shape}; it must be {shape} for {n} sites")
            if not np.isfinite(value).all():
                raise bad(field, "holds NaN or infinite values")
            if field != "acc_offset":
                rot = value.reshape(-1, 3, 3)
                eye = np.einsum("sij,skj->sik", rot, rot)
                if np.abs(eye - np.eye(3)).max() > 1e-4 or (np.linalg.det(rot) < 0).any():
                    raise bad(field, "is not a rotation (or one per site)")
        if self.pose not in POSES:
            raise bad("pose", f"{self.pose!r} is not a calibration pose ({', '.join(POSES)})")
        for field in ("heading", "mounting"):
            if not isinstance(getattr(self, field), str):
                raise bad(field, "must be a string")


def held_still(rec: Recording, what: str) -> None:
    """Refuse a held pose during which a sensor moved."""
    for j, name in enumerate(rec.sensors):
        rot = Rotation.from_matrix(rec.orientation[:, j])
        turned = (rot.mean().inv() * rot).magnitude()
        deg = float(np.degrees(np.sqrt(np.mean(turned**2))))
        a = rec.acceleration[:, j]
        acc = float(np.sqrt(np.mean(np.sum((a - a.mean(0)) ** 2, -1))))
        if deg > STILL_DEG or acc > STILL_ACC:
            raise InputError(
                f"sensor {name} moved during the {what} (turned {deg:.1f} deg rms, accelerated "
                f"{acc:.2f} m/s^2 rms; at most {STILL_DEG} deg and {STILL_ACC} m/s^2): hold "
                f"still for the whole recording and record it again"
            )


def global_to_model(reference: Recording | None, up: np.ndarray) -> np.ndarray:
    """``R_MG`` from a reference sensor held along the body's axes, else the rotation that
    takes the recording's ``up`` to the model's y (heading as recorded)."""
    if reference is not None:
        held_still(reference, "reference pose")
        return Rotation.from_matrix(reference.orientation[:, 0]).mean().as_matrix().T
    y = np.array([0.0, 1.0, 0.0])
    if np.allclose(up, y):
        return np.eye(3)
    return Rotation.align_vectors([y], [up])[0].as_matrix()


def forward_axis(r_mg: np.ndarray) -> str:
    """The recording's direction that ``R_MG`` takes to the body's front (model +z), named
    as a signed axis where it is one (``"-y"``), else as a vector."""
    from placement.deploy.recording import nearest_axis

    forward = np.asarray(r_mg).T @ np.array([0.0, 0.0, 1.0])
    axis, off = nearest_axis(forward)
    return axis if off < 1.0 else "(" + ", ".join(f"{v:.2f}" for v in forward) + ")"


#: SMPL joints of the arms (collars to hands): they need not hang the same way at each reset
ARM_JOINTS = frozenset((13, 14, *range(16, 24)))
#: an arm sensor whose x axis is more than this from horizontal in a T-pose is not strapped
#: along its bone (degrees); arm sensors' headings within this of each other agree
ARM_TILT_DEG, HEADING_TOL_DEG = 30.0, 10.0
HEADINGS = ("check", "arms", "recorded")


def arm_heading(rec: Recording, r_mg: np.ndarray, rest: np.ndarray,
                joints: Sequence[int]) -> tuple[float, int, float] | None:  # fmt: skip
    """The subject's facing in a held T-pose from its arm sensors, as a turn about the
    vertical away from the one ``r_mg`` assumes.

    In a T-pose each arm bone lies along the body's left-right axis; a sensor strapped with
    its x along the bone (however far round the arm) points its x along it too, so the
    horizontal angle between the sensor's x and its site's rest x is the heading error, up to
    half a turn (the sensor's x may point either way along the bone).

    Returns
    -------
    (float, int, float) or None
        The turn (degrees, about the model's vertical), how many arm sensors gave it and
        their largest difference from it (degrees); ``None`` with fewer than two arm sensors
        lying along their bones.
    """
    tilt = np.sin(np.radians(ARM_TILT_DEG))
    turns = []
    for j, joint in enumerate(joints):
        bone = np.asarray(rest[j])[:, 0]
        if joint not in ARM_JOINTS or abs(bone[1]) > tilt:
            continue
        x = r_mg @ Rotation.from_matrix(rec.orientation[:, j]).mean().as_matrix()[:, 0]
        if abs(x[1]) > tilt:
            continue
        turn = np.arctan2(x[0], x[2]) - np.arctan2(bone[0], bone[2])
        turns.append(np.angle(np.exp(2j * turn)) / 2)  # modulo half a turn
    if len(turns) < 2:
        return None
    mean = np.angle(np.mean(np.exp(2j * np.asarray(turns)))) / 2
    spread = max(abs(np.angle(np.exp(2j * (t - mean)))) / 2 for t in turns)
    return float(np.degrees(mean)), len(turns), float(np.degrees(spread))


def _heading(rec: Recording, r_mg: np.ndarray, rest: np.ndarray, joints, pose: str,
             heading: str) -> tuple[np.ndarray, str]:  # fmt: skip
    """``r_mg`` without a reference sensor, checked against (or turned to) the arm sensors'
    heading, and what was done, in words."""
    if heading not in HEADINGS:
        raise InputError(f"heading must be one of {', '.join(HEADINGS)}, not {heading!r}")
    axis = forward_axis(r_mg)
    if heading == "recorded":
        return r_mg, f"assumed (--heading recorded): the subject faced the recording's {axis}"
    measured = arm_heading(rec, r_mg, rest, joints) if pose == "tpose" else None
    if measured is None or measured[2] > HEADING_TOL_DEG:
        why = ("the arm sensors disagree" if measured else
               "fewer than two arm sensors strapped along the bone in a T-pose")  # fmt: skip
        if heading == "arms":
            raise InputError(f"--heading arms cannot measure the heading: {why}; give "
                             f"--reference (a sensor held along the body's axes)")  # fmt: skip
        return r_mg, (f"assumed, not checked ({why}): the subject faced the recording's "
                      f"{axis}; a turn from it goes into every mounting (--reference "
                      f"measures it)")  # fmt: skip
    turn, n, spread = measured
    if heading == "arms":
        r_mg = Rotation.from_euler("y", -turn, degrees=True).as_matrix() @ r_mg
        return r_mg, (f"from {n} arm sensors (within {spread:.1f} deg): turned {turn:+.1f} "
                      f"deg from the recording's {axis}")  # fmt: skip
    if abs(turn) > HEADING_TOL_DEG:
        raise InputError(
            f"the arm sensors ({n}, within {spread:.0f} deg of each other) put the subject's "
            f"facing {turn:+.0f} deg about the vertical from the recording's {axis} axis, the "
            f"heading assumed without --reference; that turn would go into every mounting. "
            f"Pass --heading arms to take the arm sensors' heading, --reference FILE (a "
            f"sensor held along the body's axes), or --heading recorded if the subject did "
            f"face {axis}"
        )
    return r_mg, (f"the subject faced the recording's {axis} (checked: {n} arm sensors within "
                  f"{abs(turn):.1f} deg)")  # fmt: skip


def calibrate(
    rec: Recording,
    rest: np.ndarray,
    reference: Recording | None = None,
    up=(0.0, 0.0, 1.0),
    pose: str = "tpose",
    *,
    joints: Sequence[int] = (),
    heading: str = "check",
    mounting: str = "",
) -> Calibration:
    """A calibration from a held T-pose (or N-pose, ``pose``).

    Parameters
    ----------
    rec : Recording
        The T-pose, held still, every site's sensor (the first few seconds of a session).
    rest : ndarray, shape (S, 3, 3)
        Each site's sensor orientation in the held pose (``M``;
        :func:`placement.deploy.predict.rest_orientations`).
    reference : Recording, optional
        One sensor held along the body's axes (x left, y up, z forward).
    up : vector
        The recording's vertical axis (used without a reference).
    joints : sequence of int
        Each site's SMPL joint (the bundle's mounting): which sensors are on the arms.
    heading : {"check", "arms", "recorded"}
        Without a reference: check the recording's heading against the arm sensors and
        refuse a disagreement (default), take the arm sensors' heading, or assume the
        recording's unchecked.
    mounting : str
        The bundle's mounting key, recorded in the calibration.

    Raises
    ------
    InputError
        When a sensor moved, or the arm sensors disagree with the assumed heading.
    """
    held_still(rec, {"tpose": "T-pose", "npose": "N-pose"}.get(pose, pose))
    r_mg = global_to_model(reference, np.asarray(up, dtype=float))
    if reference is not None:
        how = "from the reference sensor"
    else:
        r_mg, how = _heading(rec, r_mg, rest, joints, pose, heading)
    mean = np.stack([Rotation.from_matrix(rec.orientation[:, j]).mean().as_matrix()
                     for j in range(len(rec.sensors))])  # fmt: skip
    r_s = np.einsum("sji,kj,skl->sil", mean, r_mg, rest)  # R_GS^T R_MG^T M
    offset = np.einsum("ij,tsj->tsi", r_mg, rec.acceleration).mean(0)
    return Calibration(list(rec.sensors), r_mg.tolist(), r_s.tolist(), offset.tolist(), pose,
                       heading=how, mounting=mounting)  # fmt: skip


def reset_heading(
    cal: Calibration, rec: Recording, rest: np.ndarray, joints: Sequence[int]
) -> tuple[Calibration, float]:
    """``cal`` with its heading turned so that the subject of ``rec`` faces forward.

    Parameters
    ----------
    cal : Calibration
    rec : Recording
        The subject standing upright, facing forward, held still (a second is enough).
    rest : ndarray, shape (S, 3, 3)
        Each site's sensor orientation standing at rest (``rest_orientations(bundle)``).
    joints : sequence of int
        Each site's SMPL joint (the bundle's mounting), to find the trunk's sensor.

    Returns
    -------
    Calibration, float
        The turned calibration, and the turn: the heading drift it removed, degrees.
    """
    held_still(rec, "heading reset")
    body = [j for j, joint in enumerate(joints) if joint not in ARM_JOINTS]
    if not body:
        raise InputError("a heading reset reads a sensor on the trunk, legs or head; this "
                         "placement has arm sensors only")  # fmt: skip
    s = min(body, key=lambda j: joints[j])
    ori, _ = cal.apply(rec)
    facing = Rotation.from_matrix(ori[:, s]).mean() * Rotation.from_matrix(rest[s]).inv()
    forward = facing.apply([0.0, 0.0, 1.0])  # the body's front, model frame (y up)
    yaw = float(np.arctan2(forward[0], forward[2]))
    turn = Rotation.from_euler("y", -yaw).as_matrix()
    r_mg = turn @ np.asarray(cal.global_to_model)
    heading = f"{cal.heading}; reset by {np.degrees(yaw):+.1f} deg".lstrip("; ")
    return replace(cal, global_to_model=r_mg.tolist(), heading=heading), float(np.degrees(yaw))


def mounting_error_deg(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Angle between found and true sensor-to-segment rotations (S, 3, 3), degrees."""
    return np.degrees(Rotation.from_matrix(np.einsum("sji,sjk->sik", found, truth)).magnitude())
