"""Rows of one target each, grouped into poses: the wide position data set of several targets.

Shared by the long CSV layout and the JSON samples with a ``"target"``. Rows with equal joint
values form one pose, poses in order of first appearance; every pose has one row for each
target, targets in order of first appearance; the split, when given, is the same on every row
of a pose. Errors name the row (``where``: row and line, or row and JSON field).
"""

from __future__ import annotations

import numpy as np

from calib_core.io.dataset import MAX_TARGET_NAME, MAX_TARGETS
from calib_core.io.errors import DatasetError
from calib_core.io.values import names_text, short


def target_name(value, where):
    """``value`` as a target name: non-empty text of at most ``MAX_TARGET_NAME`` characters, kept
    as written (stripped); a number is its text (JSON ``1`` is ``"1"``)."""
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise DatasetError(f"a target is a name or a number, got {short(value)}", column="target", **where)
    name = value.strip() if isinstance(value, str) else str(value)
    if not name:
        raise DatasetError("empty target: give a name or a number", column="target", **where)
    if len(name) > MAX_TARGET_NAME:
        raise DatasetError(f"a target name of {len(name)} characters; at most {MAX_TARGET_NAME}",
                           column="target", **where)
    return name


def group_targets(rows, joint_names):
    """Group rows of one target each into poses.

    Parameters
    ----------
    rows : iterable of (where, joints, name, xyz, split)
        Per row: its location (dict of ``DatasetError`` keywords), joint values (tuple), target
        name (str), ``[x, y, z]`` and split (``'train'``, ``'test'`` or None).
    joint_names : list of str
        Names of the joint columns, for messages.

    Returns
    -------
    joints : ndarray, shape (N, n_joints)
    points : ndarray, shape (N, 3 K)
        Target k of pose i in columns 3k..3k+2.
    split : list of str or None
        Per pose.
    targets : tuple of str
        The K names.
    first_rows : ndarray of int, shape (N,)
        The row (``where["row"]``) where each pose starts.

    Raises
    ------
    DatasetError
        Naming the row of a target repeated within a pose, of a pose lacking a target (its first
        row), of a split that differs within a pose, or of a target beyond ``MAX_TARGETS``.
    """
    equal = f"equal {joint_names[0]}..{joint_names[-1]}"
    poses, targets, first, splits, row_of, cells = {}, {}, [], [], {}, []
    for where, joints, name, xyz, split in rows:
        i = poses.setdefault(joints, len(poses))
        if i == len(first):
            first.append(where)
            splits.append(split)
        elif split != splits[i]:
            raise DatasetError(f"split {split!r}, but row {first[i]['row']} of the same pose ({equal}) has "
                               f"{splits[i]!r}; all rows of a pose share the split", column="split", **where)
        k = targets.setdefault(name, len(targets))
        if len(targets) > MAX_TARGETS:
            raise DatasetError(f"target {short(name)} is target {len(targets)}; at most {MAX_TARGETS}",
                               column="target", **where)
        if (i, k) in row_of:
            raise DatasetError(f"target {name!r} again for the pose of row {first[i]['row']} (row {row_of[i, k]} "
                               f"has {equal} and this target); each pose has one row per target",
                               column="target", **where)
        row_of[i, k] = where["row"]
        cells.append((i, k, xyz))
    _check_complete(row_of, first, list(targets))
    points = np.empty((len(poses), len(targets), 3))
    index = np.array([(i, k) for i, k, _ in cells])
    points[index[:, 0], index[:, 1]] = [xyz for _, _, xyz in cells]
    split = None if splits[0] is None else splits
    first_rows = np.array([where["row"] for where in first])
    return np.array(list(poses)), points.reshape(len(poses), -1), split, tuple(targets), first_rows


def _check_complete(row_of, first, targets):
    """Raise DatasetError naming the first row of the first pose that lacks a target."""
    for i, where in enumerate(first):
        for k, name in enumerate(targets):
            if (i, k) not in row_of:
                raise DatasetError(f"the pose of this row has no row for target {name!r}; every pose needs one "
                                   f"row for each target ({names_text(targets)})", column="target", **where)
