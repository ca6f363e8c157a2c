"""The simulation presets: which robot, sensor and poses, and how large each error source is.

Error sources (all sizes are 1-sigma or amplitudes):

==========================  =====================================================
kinematic (geometric)       lengths ~ N(0, 1 mm), angles ~ N(0, 0.15 deg), then all
                            scaled together so that the nominal model with its
                            setup fitted has RMSE ``before_rmse`` (2.05 mm geometric,
                            about 2.1 mm with everything else)
joint compliance (2, 3)     dq = -k * gravity torque of the arm about joints 2 and 3
                            (upper arm 135 mm, forearm+wrist+tool at 200 mm from
                            joint 3); at the largest lever: 0.135 deg (joint 2),
                            0.090 deg (joint 3)
gear harmonics (1..6)       dq_j = sum_h a_j sin(h q_j + phi_jh), h = 2, 3 per
                            output turn; a = 0.045 deg (joints 1-3), 0.090 deg
                            (joints 4-6), phases uniform
backlash (1..3)             +-0.009 deg (0.018 deg play) by the sign of the last
                            motion of the joint
                            (poses visited in file order): not a function of q
sensor noise                N(0, 0.02 mm) per reading (cable) or per axis (tracker)
==========================  =====================================================

On the ``paper`` preset an LM fit absorbs part of the non-geometric error, as a real
calibration does (the figures: ``armcal benchmark --preset paper`` and the README).

The ``realistic`` preset (cable) and its 3-D twin ``realistic-tracker`` are sized to the
real IRB120 of ../shared/data/irb120-lasertracker instead
(``python benchmarks/fit_realistic_preset.py`` fits and checks the sizes):

==========================  =====================================================
truth                       modified DH (``irb120_mdh``) with a Hayati beta on the
                            parallel joints 2-3, sd 0.05 deg; the run fits the
                            standard-DH ``irb120``, so the model family differs
kinematic (geometric)       scaled so that the nominal model with the tracker frame
                            and tool fitted leaves 0.70 mm (3-D RMSE, geometry
                            alone) on the preset's poses; the errors before and
                            after LM against the real data's: the README and
                            ``benchmarks/fit_realistic_preset.py``
joint compliance (2, 3)     0.139 deg and 0.075 deg at the largest lever: the
                            least-squares fit of the compliance basis to the real
                            data's residual after LM (jointly with the geometry)
gear harmonics (1..5)       0.03 deg (joints 1-3), 0.015 deg (wrist), h = 2, 3: the
                            amplitudes of the same fit (0.006-0.052 deg)
backlash / repeatability    0.07 deg play, joints 1-3 (what the compliance and
                            harmonics basis leaves of the real residual after LM)
drawstring sensor           typical data-sheet figures of an incremental draw-wire
                            encoder with 1000 mm range: repeatability sd 0.05 mm,
                            resolution 0.02 mm (readings rounded), linearity
                            +-0.1 mm (0.01 % of the range) as a smooth random bow,
                            exit eyelet radius 1 mm (the exit point drifts with the
                            cable's direction: ``+ r (1 - cos(angle to the exit axis))``)
tracker (realistic-tracker) noise sd 0.01 mm per axis
==========================  =====================================================

Two presets add several targets and full poses (issue 23); both keep the fitted model family
(standard DH ``irb120``) as the truth, so every kinematic estimate has a true value, and the
``realistic`` non-geometric sizes with the geometry scaled to 0.70 mm (3-D, the first target):

==========================  =====================================================
multi-target                three reflectors SMR1-3 on one tool at the tool points
                            lm estimates on the real IRB120 data with ``--smr all``
                            (SMR1 near the flange axis, SMR2 and SMR3 75 and 150 mm
                            off it); tracker noise sd 0.01 mm per axis (the real
                            reflectors keep their distances to about 5 um)
pose-tracker                a 6-DoF probe (T-Mac style) measuring position and
                            orientation: the tool point near the flange axis, the
                            probe frame rotated off the flange by rx, ry, rz =
                            (3, -2, 40) deg (E = Rz Ry Rx); noise sd 0.03 mm per
                            axis and 0.008 deg
                            about each axis (a small random rotation in the probe frame)
==========================  =====================================================
"""
from __future__ import annotations

from dataclasses import dataclass, field

from calib_core.simulate.cable_sensor import CableSensor


@dataclass(frozen=True)
class NonGeometric:
    """Sizes of the non-geometric error sources (deg)."""

    compliance2: float = 0.135
    compliance3: float = 0.090
    harmonic_base: float = 0.045
    harmonic_wrist: float = 0.090
    backlash: float = 0.018

    def scaled(self, factor: float) -> "NonGeometric":
        return NonGeometric(*(factor * v for v in vars(self).values()))


@dataclass(frozen=True)
class Preset:
    """A simulation recipe; lengths mm, angles deg."""

    robot: str
    measurement: str
    n_poses: int
    test_fraction: float
    tool: tuple                      # true tool point, flange frame
    tool_guess: tuple | None         # what the user gives (None: each target's from the data)
    anchor: tuple = (245.0, -456.0, 6.65)
    anchor_guess_error: tuple = (2.0, -1.5, 1.0)
    cable_offset: float = 12.5
    cable_range: tuple = (150.0, 1000.0)
    tracker_rotation_deg: tuple = (0.4, -0.3, 30.0)     # base2tracker, Rz Ry Rx angles
    tracker_translation: tuple = (2500.0, 150.0, -450.0)
    before_rmse: float = 2.05
    noise_sd: float = 0.02
    nongeometric: NonGeometric = field(default_factory=NonGeometric)
    min_height: float = 80.0        # tool point above the base plane, mm
    truth_robot: str | None = None  # model family of the truth (default: the fitted robot)
    beta_sd_deg: float = 0.0        # true beta errors (joints that have one)
    cable_sensor: CableSensor | None = None    # None: Gaussian noise_sd only
    before_in_3d: bool = False      # scale the geometry by its 3-D before-RMSE (any sensor)
    harmonic_joints: int = 6        # joints 1..k carry gear harmonics
    targets: tuple | None = None    # ((name, (x, y, z)), ...): several reflectors (``tool`` the first's)
    tool_rotation_deg: tuple = (0.0, 0.0, 0.0)   # pose data: measured frame in the flange frame, rx, ry, rz
    orientation_noise_deg: float = 0.0           # pose data: sd of the rotation noise about each axis


REALISTIC_ERRORS = NonGeometric(compliance2=0.139, compliance3=0.075, harmonic_base=0.03,
                                harmonic_wrist=0.015, backlash=0.07)


PRESETS = {
    "paper": Preset(robot="irb120", measurement="cable", n_poses=120, test_fraction=0.2,
                    tool=(6.0, -4.0, 103.0), tool_guess=(5.0, -5.0, 100.0)),
    "laser-tracker": Preset(robot="irb120", measurement="position", n_poses=300, test_fraction=0.2,
                            tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0)),
    "realistic": Preset(robot="irb120", measurement="cable", n_poses=120, test_fraction=0.2,
                        tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0),
                        anchor=(350.0, -450.0, 50.0), cable_offset=0.0, cable_range=(150.0, 1150.0),
                        before_rmse=0.70, before_in_3d=True, noise_sd=0.05,
                        nongeometric=REALISTIC_ERRORS, truth_robot="irb120_mdh", beta_sd_deg=0.05,
                        cable_sensor=CableSensor(), harmonic_joints=5),
    "realistic-tracker": Preset(robot="irb120", measurement="position", n_poses=300, test_fraction=0.2,
                                tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0),
                                before_rmse=0.70, before_in_3d=True, noise_sd=0.01,
                                nongeometric=REALISTIC_ERRORS, truth_robot="irb120_mdh",
                                beta_sd_deg=0.05, harmonic_joints=5),
    "multi-target": Preset(robot="irb120", measurement="position", n_poses=300, test_fraction=0.2,
                           tool=(0.4, -3.6, 123.3), tool_guess=None,
                           targets=(("SMR1", (0.4, -3.6, 123.3)), ("SMR2", (75.4, 87.8, 216.2)),
                                    ("SMR3", (150.9, -4.1, 124.5))),
                           before_rmse=0.70, before_in_3d=True, noise_sd=0.01,
                           nongeometric=REALISTIC_ERRORS, harmonic_joints=5),
    "pose-tracker": Preset(robot="irb120", measurement="pose", n_poses=300, test_fraction=0.2,
                           tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0),
                           tool_rotation_deg=(3.0, -2.0, 40.0), orientation_noise_deg=0.008,
                           before_rmse=0.70, before_in_3d=True, noise_sd=0.03,
                           nongeometric=REALISTIC_ERRORS, harmonic_joints=5),
}
