"""The supported API: the exact names each package exports, each with a numpydoc docstring.

A name added to or removed from an ``__all__`` below is an API change: update this list,
docs/architecture.md and CHANGELOG.md together.  The modules inside the packages are
internal (docs/architecture.md), whatever their own ``__all__``.
"""

import importlib
import inspect
import re
import warnings
from pathlib import Path

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

PUBLIC = {
    "granmix": [
        "ElasticBath", "EnergyInput", "FreeCooling", "GaussianThermostat", "GranmixError",
        "Mixture", "NoSteadyStateError", "OutputError", "ParameterError", "SpecError",
        "StoreError", "Tracer", "WhiteNoise", "__version__", "heating_from_name"],
    "granmix.theory": [
        "CLOSURES", "METHODS", "SteadyState", "Transient", "collision_frequency",
        "collisional_loss", "cooling_rates", "relax", "steady_state", "temperature_rates",
        "temperature_ratio"],
    "granmix.dsmc": ["DEFAULT_BURN_IN", "DEFAULT_STEP", "DSMCResult", "Distribution",
                     "RunInfo", "Series", "TheoryComparison", "compare_with_theory",
                     "default_step", "simulate"],
    "granmix.md": ["DEFAULT_BURN_IN", "DEFAULT_STEP", "HOMOGENEITY_LIMIT", "MDResult",
                   "MDRunInfo", "Structure", "TC_LIMIT", "default_kicks", "simulate"],
    "granmix.sweep": [
        "Axis", "DEFAULT_ENGINE", "DSMCSettings", "SpecError", "StoreError", "SweepSpec",
        "assemble", "evaluate_point", "load_spec", "open_results", "parse_spec", "run_sweep",
        "write_csv", "write_netcdf"],
    "granmix.figures": ["Case", "Curve", "FIGURES", "FigureSpec", "Panel", "build_figures",
                        "plot_velocity_distributions", "theory_gamma"],
    "granmix.explore": ["State", "build_point", "create_app", "parse_state", "serve",
                        "to_query"],
}
SOURCE = Path(importlib.import_module("granmix").__file__).parent


@pytest.mark.parametrize("package", sorted(PUBLIC))
def test_the_exported_names_are_pinned(package):
    module = importlib.import_module(package)
    assert sorted(module.__all__) == PUBLIC[package]
    assert len(set(module.__all__)) == len(module.__all__)
    for name in module.__all__:
        assert hasattr(module, name), name


def _names():
    return [(p, n) for p in sorted(PUBLIC) for n in PUBLIC[p] if n != "__version__"]


@pytest.mark.parametrize("package,name", _names())
def test_every_public_name_has_a_numpydoc_docstring(package, name):
    obj = getattr(importlib.import_module(package), name)
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        # a constant: documented by a ``#:`` comment where it is defined
        pattern = re.compile(rf"^#:.*\n(?:#:.*\n)*{name}\s*[:=]", re.M)
        assert any(pattern.search(f.read_text()) for f in SOURCE.rglob("*.py")), name
        return
    doc = inspect.getdoc(obj)
    assert doc and doc.strip().splitlines()[0].strip(), f"{name}: no summary line"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpydoc warns on unknown or malformed sections
        parsed = (ClassDoc if inspect.isclass(obj) else FunctionDoc)(obj)
    documented = [part.strip().lstrip("*") for p in parsed["Parameters"]
                  for part in p.name.split(",")]
    try:
        real = set(inspect.signature(obj).parameters)
    except (TypeError, ValueError):
        return
    unknown = [p for p in documented if p not in real]
    assert not unknown, f"{name}: documented parameters not in the signature: {unknown}"


# ------------------------------------------------------------ the grouped results
def _flat_fields(cls):
    """Made-up values for every flat field of ``cls`` (a result class)."""
    import numpy as np

    values = {}
    for i, name in enumerate(cls._FLAT):
        values[name] = np.full((2, 2), float(i)) if name in (
            "collision_counts", "chi_measured", "chi_measured_err", "chi_enskog",
            "contact_values") else float(i)
    values.update(messages=("one",), success=True, message="ok", heating="white-noise")
    return values


@pytest.mark.parametrize("package, name", [("granmix.dsmc", "DSMCResult"),
                                           ("granmix.md", "MDResult")])
def test_results_are_grouped_and_read_the_flat_names_with_a_warning(package, name):
    import copy
    import pickle

    import numpy as np

    cls = getattr(importlib.import_module(package), name)
    flat = _flat_fields(cls)
    res = cls.from_flat(**flat)
    # to_dict keeps the flat names (the JSON keys), in their order
    assert list(res.to_dict()) == list(flat)
    for key, value in res.to_dict().items():
        assert np.array_equal(value, np.asarray(flat[key]).tolist()), key
    grouped = [n for n, (g, _) in cls._FLAT.items() if g is not None]
    assert {"collisions_total", "histograms", "temperature_series", "seed"} <= set(grouped)
    assert res.run.collisions_total == flat["collisions_total"]
    assert res.series.temperatures == flat["temperature_series"]
    assert res.distribution.edges == flat["histogram_edges"]
    for old in grouped:
        group, attr = cls._FLAT[old]
        with pytest.warns(DeprecationWarning, match=rf"\.{group}\.{attr}"):
            value = getattr(res, old)
        assert np.array_equal(value, getattr(getattr(res, group), attr))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert res.temperature_ratio == flat["temperature_ratio"]  # top level: no warning
        with pytest.raises(AttributeError):
            res.no_such_field  # noqa: B018
        copy.deepcopy(res)
        assert pickle.loads(pickle.dumps(res)).to_dict() == res.to_dict()
    with pytest.raises(TypeError, match="no_such_field"):
        cls.from_flat(**flat, no_such_field=1)
    if name == "MDResult":
        assert res.structure.gr == flat["gr"] and res.run.kicks == flat["kicks"]
