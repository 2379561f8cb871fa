"""The paper's numbers, to set beside a campaign's: the real robot's 14 days and Table I.

The per-day figures are the authors' released interaction histories (action_history.dat,
reward_history.dat; paper section V-D): steps, [wait, look, wave, handshake] counts, and handshakes
that succeeded (touch reading > 3) or failed (reading < 0) on each day of the real campaign.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RealRobotDay:
    """One day of the real robot's campaign (paper V-D; the authors' released histories)."""

    day: int
    steps: int
    actions: tuple[int, int, int, int]  # wait, look, wave, handshake
    handshake_success: int
    handshake_failure: int

    @property
    def success_ratio(self) -> float | None:
        """Successful handshakes over handshakes with an outcome (success or failure)."""
        n = self.handshake_success + self.handshake_failure
        return self.handshake_success / n if n else None


REAL_ROBOT_DAYS: tuple[RealRobotDay, ...] = (
    RealRobotDay(1, 2009, (503, 502, 502, 502), 83, 409),
    RealRobotDay(2, 2009, (503, 502, 502, 502), 119, 367),
    RealRobotDay(3, 620, (155, 155, 155, 155), 2, 153),
    RealRobotDay(4, 2009, (533, 565, 510, 401), 82, 319),
    RealRobotDay(5, 2009, (622, 626, 376, 385), 121, 261),
    RealRobotDay(6, 809, (209, 207, 198, 195), 44, 151),
    RealRobotDay(7, 583, (188, 171, 108, 116), 40, 76),
    RealRobotDay(8, 1105, (276, 276, 276, 277), 92, 183),
    RealRobotDay(9, 100, (7, 41, 18, 34), 34, 0),
    RealRobotDay(10, 422, (100, 119, 105, 98), 42, 56),
    RealRobotDay(11, 192, (75, 56, 31, 30), 30, 0),
    RealRobotDay(12, 46, (12, 12, 11, 11), 4, 7),
    RealRobotDay(13, 1009, (234, 287, 231, 257), 113, 144),
    RealRobotDay(14, 1009, (229, 284, 228, 268), 95, 172),
)


def real_robot_day(day: int) -> RealRobotDay | None:
    """The real robot's figures for `day` (1-based), or None past day 14."""
    return REAL_ROBOT_DAYS[day - 1] if 1 <= day <= len(REAL_ROBOT_DAYS) else None


#: Table I's rows, in the paper's order (section VI).
TABLE1_ROWS: tuple[str, ...] = ("MDARQN(Aug)", "MDARQN", "MDQN")
TABLE1_METRICS: tuple[str, ...] = ("accuracy", "tpr", "fpr", "handshake_ratio")

#: The paper's Table I (Qureshi et al., ICRA 2017, section VI; /work/shared/FACTS.md): accuracy, TPR and FPR
#: as fractions (the paper prints percent) on its 560-step test set, and the live handshake ratio of the
#: trained greedy policy; the paper reports no handshake ratio for MDARQN without augmentation (None).
PAPER_TABLE1: dict[str, dict[str, float | None]] = {
    "MDARQN(Aug)": {"accuracy": 0.952, "tpr": 0.905, "fpr": 0.0315, "handshake_ratio": 0.74},
    "MDARQN": {"accuracy": 0.913, "tpr": 0.827, "fpr": 0.0577, "handshake_ratio": None},
    "MDQN": {"accuracy": 0.953, "tpr": 0.907, "fpr": 0.0309, "handshake_ratio": 0.48},
}
