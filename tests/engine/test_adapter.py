"""The engine needs no model names: a toy third model, registered here, sweeps through
it (serially, on spawned processes, from the cache, to CSV and back); and no module of
``ipsac.engine`` imports a model (read with ast, function-level imports included)."""

from __future__ import annotations

import ast
import dataclasses
import math
import multiprocessing
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.engine import adapter as registry
from ipsac.engine.adapter import ModelAdapter, adapter_for, register_model, task_record
from ipsac.engine.cache import _Task
from ipsac.engine.result import SweepResult
from ipsac.engine.run import _run_task, sweep

ENGINE = Path(__file__).resolve().parents[2] / "src" / "ipsac" / "engine"


# ---------------------------------------------------------------- the toy model
@dataclasses.dataclass(frozen=True)
class Toy:
    """A point-to-point link: linear SNR and bandwidth [Hz]."""

    snr: float = 1.0
    bandwidth: float = 1.0

    def __post_init__(self) -> None:
        if not self.snr >= 0:
            raise ParameterError(f"snr: got {self.snr!r}; must be >= 0")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> Toy:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


TOY_COLUMNS = ("scheme", "rate", "valid", "seconds", "status")
CALLS: list[str] = []


def toy_base(params: Any) -> Toy:
    if params is None:
        return Toy()
    return params if isinstance(params, Toy) else Toy(**params)


def toy_solve(params: Toy, scheme: str, options: Mapping[str, Any]) -> float:
    CALLS.append(scheme)
    if params.snr == 0.0:
        raise InfeasibleError("no signal")
    share = 0.5 if scheme == "half" else 1.0
    return share * params.bandwidth * math.log2(1.0 + params.snr) * options.get("scale", 1.0)


def toy_record(rate: float, t0: float) -> dict[str, Any]:
    return {"rate": rate, "valid": True, "seconds": 0.0, "status": "ok"}


def toy_run(params: Toy, scheme: str, options: Mapping[str, Any]) -> dict[str, Any]:
    return task_record(scheme, lambda: toy_solve(params, scheme, options), toy_record, TOY_COLUMNS)


def toy_cost(params: Toy, scheme: str) -> float:
    return 1.0


TOY = ModelAdapter(
    name="toy",
    params_type=Toy,
    params_label="Toy",
    schemes=("full", "half"),
    default_schemes=("full",),
    base=toy_base,
    run=toy_run,
    cost=toy_cost,
    result_columns=TOY_COLUMNS,
    column_types={
        "snr": float,
        "bandwidth": float,
        "scheme": str,
        "rate": float,
        "valid": bool,
        "seconds": float,
        "status": str,
    },
    row=Toy.to_dict,
)


@pytest.fixture
def toy():
    """The toy model, registered for one test only (not the default)."""
    register_model(TOY)
    CALLS.clear()
    yield TOY
    registry.unregister_model("toy")


# Shannon rates of SNR 1, 3, 7 (linear) over 1 Hz are 1, 2, 3 bit/s, exactly.
GRID = {"snr": [1.0, 3.0, 7.0], "bandwidth": [1.0, 2.0]}
EXPECTED = [bw * share * r for r in (1.0, 2.0, 3.0) for bw in (1.0, 2.0) for share in (1.0, 0.5)]


def test_a_toy_model_sweeps_through_the_engine(toy):
    res = sweep(Toy(), GRID, ["full", "half"], workers=1, progress=False)
    assert res.columns == ("snr", "bandwidth", *TOY_COLUMNS)
    assert [row["rate"] for row in res.rows] == EXPECTED
    assert [row["scheme"] for row in res.rows] == ["full", "half"] * 6
    assert res.inputs["model"] == "toy" and res.inputs["params"] == {"snr": 1.0, "bandwidth": 1.0}
    assert res.tasks == 12 and len(CALLS) == 12


def test_defaults_options_and_model_by_name(toy):
    res = sweep({"snr": 3.0}, None, None, model="toy", workers=1, progress=False)
    assert [(r["scheme"], r["rate"]) for r in res.rows] == [("full", 2.0)]
    res = sweep(Toy(snr=3.0), options={"half": {"scale": 4.0}}, schemes="half", workers=1)
    assert res.rows[0]["rate"] == 4.0 and res.inputs["options"] == {"half": {"scale": 4.0}}
    assert adapter_for(Toy()) is TOY


def test_infeasible_task_is_a_row_not_an_error(toy):
    res = sweep(Toy(), {"snr": [0.0, 1.0]}, workers=1, progress=False)
    assert res.rows[0]["status"] == "infeasible: no signal" and math.isnan(res.rows[0]["rate"])
    assert res.rows[0]["valid"] is False and res.rows[1]["rate"] == 1.0


def test_toy_csv_round_trip_finds_the_model_from_the_header(toy, tmp_path):
    res = sweep(Toy(), GRID, ["full"], workers=1, progress=False)
    path = res.to_csv(tmp_path / "toy.csv")
    assert '# model: "toy"\n' in path.read_text()
    back = SweepResult.from_csv(path)
    assert back == res and back.column("snr").dtype == float


def test_a_csv_of_an_unregistered_model_is_refused(toy, tmp_path):
    path = sweep(Toy(), None, workers=1, progress=False).to_csv(tmp_path / "toy.csv")
    registry.unregister_model("toy")
    with pytest.raises(ParameterError, match=r"toy.csv'.*model: got 'toy'"):
        SweepResult.from_csv(path)


def test_toy_cache_resumes(toy, tmp_path):
    first = sweep(Toy(), GRID, ["full"], workers=1, progress=False, cache_dir=tmp_path)
    CALLS.clear()
    again = sweep(Toy(), GRID, ["full", "half"], workers=1, progress=False, cache_dir=tmp_path)
    assert first.cached == 0 and again.cached == 6 and CALLS == ["half"] * 6
    assert [row["rate"] for row in again.rows] == EXPECTED


def test_toy_runs_on_spawned_workers(toy):
    """Workers are fresh interpreters: the task carries its adapter by pickle, and
    unpickling imports this module there; no parent state is needed."""
    res = sweep(Toy(), GRID, ["full", "half"], workers=2, progress=False)
    assert [row["rate"] for row in res.rows] == EXPECTED
    assert CALLS == []  # every solve ran in a worker


@pytest.mark.parametrize("method", ["forkserver", "fork"])
def test_a_task_runs_under_other_start_methods(method):
    """The worker function and a task (its adapter included) pickle by reference; a
    worker needs no registration, here none at all (the toy is not registered)."""
    if method not in multiprocessing.get_all_start_methods():
        pytest.skip(f"no {method} start method here")
    task = _Task(Toy(snr=3.0, bandwidth=2.0), "half", {}, TOY, "toy")
    context = multiprocessing.get_context(method)
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        record = pool.submit(_run_task, task).result()
    assert record == {"rate": 2.0, "valid": True, "seconds": 0.0, "status": "ok"}


def test_unregistered_model_is_refused():
    with pytest.raises(ParameterError, match=r"params: expected .* or a mapping, got Toy"):
        sweep(Toy(), workers=1)
    with pytest.raises(ParameterError, match="model: got 'toy'"):
        sweep(None, model="toy", workers=1)


def test_an_adapter_without_the_task_columns_is_refused():
    with pytest.raises(ParameterError, match="must start with 'scheme'"):
        dataclasses.replace(TOY, result_columns=("scheme", "rate"))
    with pytest.raises(ParameterError, match="default scheme"):
        dataclasses.replace(TOY, default_schemes=("quarter",))


# ------------------------------------------------------ no model in the engine
MODELS = ("ipsac.letter", "ipsac.network", "ipsac.cli", "ipsac.sweep")


def _imports(source: str, package: str) -> set[str]:
    """Every module an ``import`` names in ``source`` (at any depth), made absolute."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1]
            module = ".".join(base + [node.module or ""]) if node.level else node.module or ""
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def _model_imports(found: set[str]) -> set[str]:
    return {m for m in found if any(m == p or m.startswith(p + ".") for p in MODELS)}


def test_the_import_reader_sees_lazy_and_relative_imports():
    source = "def f():\n    from ipsac.letter import params\n    from ..network import scenario\n"
    assert _model_imports(_imports(source, "ipsac.engine")) == {
        "ipsac.letter.params",
        "ipsac.network.scenario",
    }


def test_the_engine_imports_no_model():
    modules = sorted(ENGINE.glob("*.py"))
    assert {p.name for p in modules} >= {"run.py", "result.py", "spec.py", "cache.py"}
    bad = {
        p.name: sorted(found)
        for p in modules
        if (found := _model_imports(_imports(p.read_text(), "ipsac.engine")))
    }
    assert not bad, f"engine modules import a model: {bad}"


def test_the_engine_names_no_model():
    """No string constant of the engine's code names a package model."""
    for path in sorted(ENGINE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                assert node.value not in ("letter", "network"), (path.name, node.value)
