"""``summary.xlsx`` (``--xlsx`` or ``output.xlsx: true``): the summary, ``trajectory_max``
and the checks as the sheets of one workbook."""

from __future__ import annotations

from pathlib import Path

from screwerr.products.base import Finished, Product
from screwerr.products.summary import summary_frame

CHECK_COLUMNS = ["check", "column", "stat", "op", "limit", "value", "pose", "t_s",
                 "passed"]


def extremes_frame(extremes: dict):
    """``trajectory_max`` as a long table: column, statistic, value, pose, t_s."""
    import pandas as pd

    rows = [{"column": c, "statistic": st, **v} for c, per in extremes.items()
            for st, v in per.items()]
    return pd.DataFrame(rows, columns=["column", "statistic", "value", "pose", "t_s"])


def checks_frame(checks: list[dict]):
    import pandas as pd

    return pd.DataFrame(checks, columns=CHECK_COLUMNS)


class Workbook(Product):
    name = "workbook"

    @classmethod
    def applies(cls, plan) -> bool:
        return plan.xlsx

    def finish(self, run: Finished, stage: Path) -> dict:
        from screwerr.results.writers import write_xlsx

        write_xlsx(stage / "summary.xlsx",
                   {"summary": summary_frame(run),
                    "trajectory_max": extremes_frame(run.extremes),
                    "checks": checks_frame(run.checks)})
        return {}
