"""Gear files: ``[gear]`` (the Appendix A gear) or ``[state_space]`` (any linear gear)."""

from pathlib import Path

__all__ = ["load_system"]


def load_system(path=None, *, coulomb_friction=None, freeplay=None, friction_gated_by_freeplay=True):
    """The :class:`ShimmySystem` of a gear file (default: Appendix B).

    A ``[gear]`` file gives the Appendix A gear with its ``[nonlinear]`` table; a
    ``[state_space]`` file gives the matrices and ``[[nonlinearity]]`` entries
    (:mod:`shimmylib.system.state_space`). ``coulomb_friction`` / ``freeplay`` (pint
    strings or Quantities) override the level of the file's one Coulomb / freeplay entry.
    """
    from ..parameters import APPENDIX_B_FILE, _read_toml, load_gear, load_nonlinearities
    from .appendix_a import appendix_a_system
    from .state_space import state_space_system

    path = Path(path) if path else APPENDIX_B_FILE
    doc = _read_toml(path)
    if "state_space" in doc:
        system = state_space_system(doc, source=path.name)
        for name, value in (("coulomb_friction", coulomb_friction), ("freeplay", freeplay)):
            if value is not None:
                system = system.with_parameter(name, value)
        return system
    nl = load_nonlinearities(path)
    return appendix_a_system(
        load_gear(path),
        coulomb_friction if coulomb_friction is not None else nl.coulomb_friction,
        freeplay if freeplay is not None else nl.freeplay,
        friction_gated_by_freeplay=friction_gated_by_freeplay,
    )
