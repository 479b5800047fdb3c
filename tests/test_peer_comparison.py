"""The report section comparing the IK libraries with their imitation, on a hand-made table."""

from __future__ import annotations

import pandas as pd

from methods.peers.comparison import FAMILY, ik_libraries_section


def _row(method: str, family: str, scenario: str, **metrics: float) -> dict[str, object]:
    return {"method": method, "family": family, "status": "ok", "scenario": scenario, **metrics}


def test_section_lists_each_library_beside_weighted_qp_with_ratios():
    t = pd.DataFrame(
        [
            _row("weighted_qp", "weighted QP", "paper_sim", success=1.0, viol_norm_max=0.25,
                 max_jump_qdot=2.66, solve_median_us=100.0),
            _row("pink", FAMILY, "paper_sim", success=1.0, viol_norm_max=0.08,
                 max_jump_qdot=2.0, solve_median_us=130.0),
            _row("simetti", "activation-function recursion", "paper_sim", success=1.0,
                 viol_norm_max=0.0, max_jump_qdot=0.08, solve_median_us=40.0),
        ]
    )  # fmt: skip
    text = ik_libraries_section(".", t)
    assert "### paper_sim" in text and "| pink | 1 | 0.08 | 2 | 130 | 1.3 |" in text
    assert "simetti" not in text.split("### paper_sim")[1]
    assert "control-barrier" in text


def test_section_is_empty_without_both_sides():
    t = pd.DataFrame([_row("pink", FAMILY, "pool", success=1.0, solve_median_us=1.0)])
    assert ik_libraries_section(".", t) == ""


def test_the_section_reads_a_table_without_the_timing_column():
    """A results table of only the key columns and success: the rows, no ratio column."""
    import pandas as pd

    from methods.peers.comparison import ik_libraries_section

    t = pd.DataFrame(
        {
            "method": ["weighted_qp", "pink"],
            "family": ["weighted QP", "IK library (weighted QP)"],
            "status": ["ok", "ok"],
            "scenario": ["paper_sim", "paper_sim"],
            "success": [True, False],
        }
    )
    text = ik_libraries_section(".", t)
    assert "| pink | 0 |" in text and "solve /" not in text
