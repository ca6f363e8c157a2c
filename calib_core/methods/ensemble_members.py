"""The ensemble's members as named estimators (scikit-learn's stacking convention).

A member is a method key or a ``VARIANTS`` name, optionally ``"@p"`` on another
parameterisation p, or ``"a+b"``: compensator b on the fitted member a. Each member and each
member's base is an estimator named by it, with the ensemble's settings by default
(:func:`default_member`), its options ``name__option`` (``phys3__harmonics``,
``phys3+rbf__n_centers``); a boosting round's method is the ``base`` stage's estimator of that
key (``base__ga__generations``). :class:`NamedMembers` gives the ensemble deep ``get_params`` /
``set_params`` over them and translates the dicts it took before, which the form still takes
(``member_options``, ``base_options``).
"""
from __future__ import annotations

from calib_core.methods.base import Calibrator
from calib_core.methods.constraints import Members, Methods
from calib_core.methods.registry import algorithm_keys, calibrator_class, make_calibrator

PARAMETERISATIONS = ("mdh",)                        # the "@p" of a member "base@p"
MEMBER_COMPENSATORS = ("svm", "rbf", "ann", "bp")   # b of a member "a+b"
# Named member variants: name -> (method key, options).
VARIANTS = {"phys3": ("phys", {"harmonics": (1, 2, 3)})}
# Network settings inside the stack (K + 1 fits per member): a member on its own (``svm``:
# geometry + network on the nominal model) runs 3 networks of svm's 400 iterations with the
# sine-cosine features (with 5 folds, 5 networks took two thirds of em's time); a network on a
# fitted member's residual (the b of "a+b", ``COMPENSATOR_OPTIONS``) runs lighter.
MEMBER_OPTIONS = {
    "svm": {"features": "trig", "n_networks": 3},
    "bp": {"max_iter": 100},
    "rbf": {"width_factors": (1.0, 2.0), "lambdas": (1e-3, 1e-2, 1e-1)},
    "ann": {"n_networks": 1, "max_iter": 150},
}
COMPENSATOR_OPTIONS = {**MEMBER_OPTIONS, "svm": {"n_networks": 1, "features": "trig", "max_iter": 150}}


MEMBERS = Members(variants=tuple(VARIANTS), compensators=MEMBER_COMPENSATORS, exclude=("em",),
                  parameterisations=PARAMETERISATIONS)
METHODS = Methods(1, 32, exclude=("em",))


def parse_member(name: str) -> tuple[str, str, str]:
    """``"phys3@mdh+rbf"`` -> (base ``"phys3@mdh"``, parameterisation ``"mdh"``, compensator ``"rbf"``)."""
    base, _, comp = name.partition("+")
    return base, base.partition("@")[2], comp


def estimator_names(members) -> list[str]:
    """The named estimators of ``members`` (sorted): each member, and each member's base (the
    ``a`` of "a+b", fitted once and shared by the members on it)."""
    return sorted({*members, *(parse_member(n)[0] for n in members)})


def part_of(name: str) -> str:
    """The method key or variant an estimator ``name`` runs: b of "a+b", else the name before "@"."""
    base, _, comp = parse_member(name)
    return comp or base.partition("@")[0]


def default_member(name: str) -> Calibrator:
    """The unfitted estimator ``name`` with the ensemble's settings: the b of "a+b" with
    ``COMPENSATOR_OPTIONS``; a member or base with ``MEMBER_OPTIONS`` and its variant's options."""
    part = part_of(name)
    if parse_member(name)[2]:
        return make_calibrator(part, **COMPENSATOR_OPTIONS.get(part, {}))
    key, options = VARIANTS.get(part, (part, {}))
    return make_calibrator(key, **{**MEMBER_OPTIONS.get(key, {}), **options})


def _option_of(part: str, option: str) -> bool:
    """Whether ``option`` is one of the method ``part`` (a key or a ``VARIANTS`` name) runs."""
    key = VARIANTS.get(part, (part,))[0]
    return key in algorithm_keys() and option in calibrator_class(key).option_names()


def _nested(prefix: str, estimator_or_class, values: bool) -> dict:
    """``{prefix__option: value}`` of an estimator (``values``) or ``{prefix__option: constraints}``
    of a method class; ``random_state`` is the ensemble's to give."""
    if values:
        return {f"{prefix}__{o}": v for o, v in estimator_or_class.get_params().items() if o != "random_state"}
    return {f"{prefix}__{o}": c for o, c in estimator_or_class.option_constraints().items()}


class NamedMembers(Calibrator):
    """The ensemble's options over its named estimators: ``members``, ``methods`` and
    ``member_compensator`` name them, ``estimators`` and ``base`` hold those set otherwise than
    the defaults (``{name: estimator}``, ``{method key: estimator}``)."""

    # the dicts of options the ensemble took before its members were estimators (and the form's)
    legacy_names = {"member_options": "estimators", "base_options": "base"}

    def member(self, name: str) -> Calibrator:
        """The unfitted estimator ``name`` (a member or a member's base): the one set, else the default."""
        return self.estimators[name] if name in self.estimators else default_member(name)

    def round_method(self, key: str) -> Calibrator:
        """The unfitted estimator of the boosting rounds of method ``key`` (the ``base`` stage's)."""
        return self.base[key] if key in self.base else make_calibrator(key)

    @classmethod
    def _names(cls, members) -> list[str]:
        """:func:`estimator_names` of ``members``; none while ``members`` breaks its constraint."""
        return estimator_names(members) if MEMBERS.accepts(members) else []

    @classmethod
    def _round_keys(cls, methods, member_compensator) -> list[str]:
        """Method keys of the rounds and the round compensator (those valid), once each."""
        keys = list(methods) if METHODS.accepts(methods) else []
        if member_compensator in MEMBER_COMPENSATORS:
            keys.append(member_compensator)
        return list(dict.fromkeys(keys))

    @classmethod
    def option_names(cls) -> list[str]:
        """The form's options: the own ones, with the members' and the rounds' as their dicts
        (``member_options``, ``base_options``), since ``name__option`` names depend on ``members``."""
        dicts = {stage: old for old, stage in cls.legacy_names.items()}
        return [dicts.get(n, n) for n in cls._option_names() if n != "random_state"]

    @classmethod
    def option_defaults(cls) -> dict:
        """``{form option: default}`` (the dicts' default is None: the ensemble's settings)."""
        params = cls().get_params(deep=False)
        return {name: params.get(name) for name in cls.option_names()}

    @classmethod
    def option_constraints_for(cls, options: dict) -> dict[str, list]:
        """The form's constraints and ``name__option`` / ``base__key__option`` ones for the members,
        rounds and ``base__key`` methods ``options`` names (the defaults where it names none)."""
        em = cls()
        out = cls.option_constraints()
        for name in cls._names(options.get("members", em.members)):
            out.update(_nested(name, type(default_member(name)), values=False))
        given = {n.split("__")[1] for n in options if n.startswith("base__") and n.count("__") > 1}
        keys = cls._round_keys(options.get("methods", em.methods), options.get("member_compensator",
                                                                               em.member_compensator))
        for key in dict.fromkeys([*keys, *(k for k in given if k in algorithm_keys() and k != cls.key)]):
            out.update(_nested(f"base__{key}", calibrator_class(key), values=False))
        return out

    def get_params(self, deep: bool = True) -> dict:
        """Options as given to ``__init__``; ``deep``: the members' and the rounds' estimators as
        ``name__option`` and ``base__key__option`` instead of ``estimators`` and ``base``."""
        out = super().get_params(deep=False)
        if not deep:
            return out
        del out["estimators"], out["base"]
        for name in self._names(self.members):
            out.update(_nested(name, self.member(name), values=True))
        for key in self._round_keys(self.methods, self.member_compensator):
            out.update(_nested(f"base__{key}", self.round_method(key), values=True))
        return out

    def translate_legacy(self, options: dict) -> dict:
        """``{new name: (value, the name the user gave)}``: ``member_options[part][option]`` for
        each estimator of the members (given or current) that runs ``part`` (:func:`part_of`),
        ``base_options[key][option]`` as ``base__key__option``; the options of a part that no
        member runs are dropped when they are its method's (as before: nothing used them)."""
        names = self._names(options.get("members", self.members))
        out = {}
        for name, value in options.items():
            if name == "member_options":       # a part no member runs keeps only unknown options (named)
                for part, given in (value or {}).items():
                    runs = [n for n in names if part_of(n) == part]
                    out.update({f"{n}__{k}": (v, f"{name}.{part}.{k}") for k, v in given.items()
                                if runs or not _option_of(part, k) for n in runs or [part]})
            elif name == "base_options":
                out.update({f"base__{key}__{k}": (v, f"{name}.{key}.{k}") for key, given in (value or {}).items()
                            for k, v in given.items()})
            else:
                out[name] = (value, name)
        return out

    def set_params(self, **options) -> "NamedMembers":
        """Set own options, a member's or base's option as ``name__option``, a round method's as
        ``base__key__option``, or by ``member_options`` / ``base_options``.

        Raises ValueError naming each unknown option as it was given; nothing is set then.
        """
        given = self.translate_legacy(options)
        own = {n: dict(v or {}) if n in self.legacy_names.values() else v
               for n, (v, _) in given.items() if n in self._option_names()}
        view = {n: getattr(self, n) for n in self._option_names()} | own
        unknown = []
        for name, (_, label) in given.items():
            target, _, option = name.partition("__")
            if target == "base" and option:
                key, _, option = option.partition("__")
                reachable = key in algorithm_keys() and key != self.key and \
                    option in type(view["base"].get(key) or calibrator_class(key)()).option_names()
            elif option:
                reachable = target in self._names(view["members"]) and option in type(
                    view["estimators"].get(target) or default_member(target)).option_names()
            else:
                reachable = name in own
            if not reachable:
                unknown.append(label)
        if unknown:
            raise ValueError(f"{self.key}: unknown option(s) {sorted(set(unknown))}; known: {self.option_names()} "
                             f"and name__option of {self._names(view['members'])} and base__key__option")
        for name, value in own.items():
            setattr(self, name, value)
        for name, (value, _) in given.items():
            target, _, option = name.partition("__")
            if target == "base" and option:
                key, _, option = option.partition("__")
                self.base.setdefault(key, make_calibrator(key)).set_params(**{option: value})
            elif option:
                self.estimators.setdefault(target, default_member(target)).set_params(**{option: value})
        return self
