"""spinerig: the kinematic spine model of Monheit & Badler (1991) from Python.

Angles are degrees everywhere. A target is, per degree of freedom (flexion, axial, lateral), the sum of
every joint's angle. Joints are named as the rig names them (``C7_T1`` … ``L5_S1``, top to bottom) or
given by index. Every function raises :class:`Error` with the sentence the ``spinerig`` command line
prints for the same input.
"""

from collections.abc import Mapping, Sequence
from os import PathLike
from typing import Any, TypedDict

__version__: str
BUILTIN_RIGS: list[str]
"""Names of the built-in rigs, the default first."""
BUILTIN_CLIPS: list[str]
"""Names of the built-in clips."""

class Error(ValueError):
    """A spinerig input is wrong; the message names the file or argument, the field and the fix."""

class DofAngles(TypedDict):
    """One value per degree of freedom, degrees."""

    flexion: float
    axial: float
    lateral: float

class DofFlags(TypedDict):
    flexion: bool
    axial: bool
    lateral: bool

class JointAngles(TypedDict):
    """One joint's absolute angles, degrees (rest included)."""

    name: str
    flexion: float
    axial: float
    lateral: float

class BendResult(TypedDict):
    """What ``spinerig bend --json`` prints."""

    target: DofAngles
    sum: DofAngles
    reached: DofFlags
    joints: list[JointAngles]

class Playback(TypedDict):
    """Every frame of a clip: ``frames[k][j]`` is joint ``j``'s (flexion, axial, lateral) at ``k / fps`` s."""

    name: str
    fps: int
    duration: float
    joints: list[str]
    targets: list[list[float]]
    frames: list[list[list[float]]]

RigLike = str | PathLike[str] | Mapping[str, Any]
"""A built-in rig name, a rig file's path, or a rig mapping as :func:`rig` returns."""
Joint = str | int
"""A joint name (``"T12_L1"``) or index (0 = the top joint)."""
Target = Sequence[float] | Mapping[str, float]
"""Three degrees ``(F, A, L)`` or a mapping with ``flexion``, ``axial``, ``lateral``."""
PoseLike = Mapping[str, Any] | str | PathLike[str]
"""A pose mapping (as :func:`bend` returns; only ``joints`` is read) or a pose JSON file's path."""
Paths = str | PathLike[str] | Sequence[str | PathLike[str]]

def bend(
    target: Target,
    rig: RigLike | None = "adult-average",
    *,
    current: PoseLike | None = None,
    from_: Joint | None = None,
    to: Joint | None = None,
    initiator: Joint | None = None,
    resistor: Joint | None = None,
    resistance: float | None = None,
    zero_interp: bool = True,
    coupling: bool = False,
    coupled_limits: bool = False,
) -> BendResult:
    """Bend the spine towards ``target`` with Bendspine, as ``spinerig bend --json``.

    ``current`` is the starting pose (default: the rig's rest pose); ``from_``/``to`` the active range
    (default: every joint; either order); ``initiator`` where the movement begins (default: the middle
    of the range); ``resistor`` and ``resistance`` in [0, 1] (default: none, 0); ``zero_interp``
    interpolates through the rest position. Returns target, sum, reached and every joint's angles.
    """

def rig(rig: RigLike | None = "adult-average", *, stature: float | None = None, weight: float | None = None) -> dict[str, Any]:
    """Load and validate a rig, re-sized to ``stature`` (metres) / ``weight`` (kg) when given; returns the
    mapping ``spinerig rig show --json [--stature M] [--weight KG]`` prints."""

def bake(
    clips: str | PathLike[str] | Sequence[str | PathLike[str]],
    output: Paths,
    *,
    rig: RigLike | None = "adult-average",
    fps: int | None = None,
    cycles: int | None = None,
    duration: float | None = None,
    skin: str = "smooth",
    body: str = "figure",
    stature: float | None = None,
    weight: float | None = None,
) -> list[str]:
    """Bake clips (built-in names or clip files; one animation each) and write the animated asset.

    As ``spinerig bake``: ``fps`` (default: the clip's, else 30), ``cycles`` or ``duration`` (seconds),
    ``skin`` ``"smooth"`` or ``"slices"``, ``body`` ``"figure"`` (the whole body) or ``"torso"``; the format follows each output's extension (.glb, .gltf,
    .usda); ``stature`` (metres) and ``weight`` (kg) re-size the body as ``--stature`` / ``--weight``.
    Returns the paths written.
    """

def pose(
    output: Paths,
    target: Target | None = None,
    rig: RigLike | None = "adult-average",
    *,
    current: PoseLike | None = None,
    from_: Joint | None = None,
    to: Joint | None = None,
    initiator: Joint | None = None,
    resistor: Joint | None = None,
    resistance: float | None = None,
    zero_interp: bool = True,
    coupling: bool = False,
    coupled_limits: bool = False,
    skin: str = "smooth",
    body: str = "figure",
    stature: float | None = None,
    weight: float | None = None,
) -> list[str]:
    """Write the posed, rigged asset, as ``spinerig pose``: bent towards ``target`` with the
    :func:`bend` options (``coupling`` and ``coupled_limits`` included), or the ``current`` (default:
    rest) pose when ``target`` is None; ``body`` ``"figure"`` (the whole body, the default) or
    ``"torso"``; ``stature`` (metres) and ``weight`` (kg) re-size the body as ``--stature`` / ``--weight``."""

def play(
    clip: str | PathLike[str],
    rig: RigLike | None = "adult-average",
    *,
    fps: int | None = None,
    cycles: int | None = None,
    duration: float | None = None,
) -> Playback:
    """Play one clip and return every frame's joint angles (degrees, the solver's own values)."""

def corrective_weights(joints: PoseLike, rig: RigLike | None = "adult-average", shapes: Sequence[str] | None = None) -> dict[str, float]:
    """The corrective shapes' weights of a pose, ``{"flex_<J>": w, "ext_<J>": w, …}`` in [0, 1]:
    ``w_flex = max(0, f − rest) / (max − rest)``, ``w_ext = max(0, rest − f) / (rest − min)``. With
    ``shapes`` (a mesh's shape names), also the weights of its relax shapes ``relax_<F>_<A>_<L>``: radial-basis
    interpolation over the pose's sums, 1 at each shape's example pose, 0 at rest and at the others."""

def pose_mapping(angles: Sequence[Sequence[float]], rig: RigLike | None = "adult-average") -> dict[str, Any]:
    """Name a list of (F, A, L) triples (rig order) as a pose mapping ``{"joints": [...]}``."""

def skeleton(rig: RigLike | None = "adult-average", body: str = "torso") -> dict[str, Any]:
    """The rig's skeleton in the glTF frame (+Y up, metres): node ``names`` (``sacrum``, the joints bottom
    to top, ``head``, then for ``body="figure"`` the figure's neck, skull and limb bones), ``parents``,
    ``offsets``, ``rest_rotations`` (local, [w, x, y, z]), ``rest_world`` (world rotations) and
    ``rest_positions`` (world), all in the rest pose of the assets of that body."""
