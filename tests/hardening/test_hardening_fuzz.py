"""Schemathesis against the app's own /openapi.json, in-process over the ASGI app and a real run:
every operation answers without a 5xx, with a documented status, content type and body schema.

Bounded and repeatable: a fixed number of examples per operation, derandomized (the examples
depend only on the test's name, so CI sees the same ones every time), no example database.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import schemathesis
from hardening_support import RENDERED_FRAMES, SMALL_CHECKPOINTS, SMALL_INTERVALS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.schemas import APIOperation, BaseSchema

from cac_explain.server import create_app
from cac_explain.server.routers.compare import FILES as COMPARISON_FILES

EXAMPLES_PER_OPERATION = 40
RUN_ID = "small"  # the id the server gives the fixture's run (its directory's name)

# Left out, each for a reason: POST render queues minutes of recording and rendering, POST viser
# starts a Viser server, and /api/events never ends (it is the live stream). Their parameters
# are the same validated types as the GET routes' and tests/hardening/test_hardening_hostile.py
# sends them hostile input.
EXCLUDED_METHODS = ("POST",)
EXCLUDED_PATHS = ("/api/events",)
# A check's results exist only once a POST started it (and POSTs are left out above), so this
# GET answers "not_started" here; tests/server/test_server_interventions.py starts and reads checks.
WITHOUT_DATA_UNTIL_POSTED = ("GET /api/runs/{run_id}/interventions",)


def _fuzzed_labels() -> list[str]:
    """Every operation of the schema a run-less app documents (building it starts nothing)."""
    paths = create_app([]).openapi()["paths"]
    return sorted(
        f"{method.upper()} {path}"
        for path, methods in paths.items()
        for method in methods
        if path not in EXCLUDED_PATHS and method.upper() not in EXCLUDED_METHODS
    )


@pytest.fixture(scope="module")
def api_schema(small_run: Path) -> BaseSchema:
    schema = schemathesis.openapi.from_asgi("/openapi.json", create_app([small_run]))
    return schema.exclude(method=list(EXCLUDED_METHODS)).exclude(path=list(EXCLUDED_PATHS))


def _operation(schema: BaseSchema, label: str) -> APIOperation:
    for result in schema.get_all_operations():
        operation = result.ok()
        if operation.label == label:
            return operation
    raise LookupError(f"{label} is not in the app's schema")


# Path parameters drawn from the run's real data: random integers up to 2**53 almost never hit an
# interval, a checkpoint or a rendered frame, and then the 200 answers would go unchecked.
REAL_PATH_PARAMETERS: dict[str, st.SearchStrategy] = {
    "run_id": st.just(RUN_ID),
    "step": st.sampled_from(sorted({*range(SMALL_INTERVALS), *SMALL_CHECKPOINTS, 10**6})),
    "index": st.integers(0, RENDERED_FRAMES),  # RENDERED_FRAMES itself is one past the last
    # Every download the compare card links to (a figure and a table may share a stem).
    "name": st.sampled_from(COMPARISON_FILES),
}


# One value of each that the fixture's run has: an interval and a checkpoint (0), a rendered frame.
KNOWN_GOOD = {
    "run_id": RUN_ID, "step": SMALL_CHECKPOINTS[0], "index": 0, "name": COMPARISON_FILES[0],
}  # fmt: skip


def _cases(operation: APIOperation) -> st.SearchStrategy:
    """Random path parameters find the 404s and 422s; real ones reach the data and the 200s;
    negative cases (with the real run's id) break the declared types of the rest."""
    real = {
        name: strategy
        for name, strategy in REAL_PATH_PARAMETERS.items()
        if f"{{{name}}}" in operation.path
    }
    strategies = [
        operation.as_strategy(GenerationMode.POSITIVE),
        operation.as_strategy(GenerationMode.NEGATIVE),
    ]
    if real:
        strategies += [
            st.fixed_dictionaries(real).flatmap(
                lambda values, mode=mode: operation.as_strategy(mode, path_parameters=values)
            )
            for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE)
        ]
    return st.one_of(strategies)


@pytest.mark.parametrize("label", _fuzzed_labels())
def test_every_operation_conforms_to_its_schema_and_never_answers_5xx(
    api_schema: BaseSchema, label: str
) -> None:
    operation = _operation(api_schema, label)
    statuses: set[int] = set()

    def validate(case: schemathesis.Case) -> None:
        # Every default check: no 5xx, documented status code, content type, headers, and
        # the response body against the response model.
        response = case.call_and_validate()
        statuses.add(response.status_code)

    settings(
        max_examples=EXAMPLES_PER_OPERATION,
        derandomize=True,
        database=None,
        # No deadline: a timing assertion fails here beside a training run for no fault of the
        # server; the latency targets live in benchmarks/serve_load.py.
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )(given(case=_cases(operation))(validate))()
    assert all(status < 500 for status in statuses)
    parameters = set(re.findall(r"{(\w+)}", operation.path))
    if parameters <= set(REAL_PATH_PARAMETERS) and label not in WITHOUT_DATA_UNTIL_POSTED:
        # The random draws reach the data only by chance; one request with known-good values
        # reaches it always (and is checked like every draw).
        validate(operation.Case(path_parameters={name: KNOWN_GOOD[name] for name in parameters}))
        assert 200 in statuses, f"{label} never reached real data: {sorted(statuses)}"
