"""Every bad input of ``tests/bad_inputs.py`` gets its error, and ``docs/bad_inputs.md`` lists exactly those cases."""

from __future__ import annotations

import pytest
from bad_inputs import CASES, TABLE, Case, shared_files, table


@pytest.mark.parametrize("case", CASES, ids=[f"{number}" for number in range(1, len(CASES) + 1)])
def test_a_bad_input_stops_at_the_door_with_a_message_naming_it(case: Case) -> None:
    with pytest.raises(case.error) as raised:
        case.run(shared_files())
    assert case.message in str(raised.value)


def test_the_bad_input_table_is_the_one_the_cases_give() -> None:
    assert len(CASES) >= 30
    assert TABLE.read_text() == table(), "docs/bad_inputs.md is out of date: run `python tests/bad_inputs.py`"
