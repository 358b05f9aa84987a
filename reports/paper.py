"""What the paper publishes and how it draws it: Tables 1-2, the demo sets' success rates, the colours of
its figures and which grid each of Figures 2-15 shows (paper text, "Experiments"; shared/REFERENCE.md)."""

from __future__ import annotations

from dataclasses import dataclass

TASKS = ("push", "pick_and_place")
TASK_LABEL = {"push": "Push", "pick_and_place": "Pick-and-place"}

# The methods of Tables 1-2 in the paper's row order, with its colours ("The red, black, blue, purple,
# and cyan curves correspond to GAIL, DDPG with random sampling, DDPG with HER mechanism, DDPGfD and our
# method"). DDPG and DDPG+HER use no demos, so their cells carry quality "none".
METHODS = ("gail", "ddpg", "ddpg_her", "ddpgfd", "td3_caher")
OURS = "td3_caher"
NO_DEMO = ("ddpg", "ddpg_her")
LABEL = {"gail": "GAIL", "ddpg": "DDPG", "ddpg_her": "DDPG+HER", "ddpgfd": "DDPGfD", "td3_caher": "Ours (TD3+CAHER)"}
COLOR = {"gail": "red", "ddpg": "black", "ddpg_her": "blue", "ddpgfd": "purple", "td3_caher": "darkturquoise"}
DEMO_COLOR = "green"  # "The green dashed line represents the success rate of demonstrations."
# Algorithms beyond the paper that a grid may hold get these, in order of appearance (no red, green or cyan).
EXTRA_COLORS = ("tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:gray")

# Table 1 (high-quality demos) and Table 2 (low quality): (best performance, learning time in minutes).
PAPER_TABLE = {
    "table1": {
        "gail": {"push": (0.86, 600), "pick_and_place": (0.89, 630)},
        "ddpg": {"push": (0.39, 368), "pick_and_place": (0.10, 165)},
        "ddpg_her": {"push": (1.00, 285), "pick_and_place": (0.99, 482)},
        "ddpgfd": {"push": (1.00, 240), "pick_and_place": (1.00, 268)},
        "td3_caher": {"push": (1.00, 241), "pick_and_place": (1.00, 272)},
    },
    "table2": {
        "gail": {"push": (0.48, 492), "pick_and_place": (0.39, 540)},
        "ddpg": {"push": (0.39, 368), "pick_and_place": (0.10, 165)},
        "ddpg_her": {"push": (1.00, 285), "pick_and_place": (0.99, 482)},
        "ddpgfd": {"push": (0.99, 294), "pick_and_place": (0.87, 254)},
        "td3_caher": {"push": (1.00, 245), "pick_and_place": (1.00, 277)},
    },
}
TABLE_QUALITY = {"table1": "high", "table2": "low"}
# Success rates of the paper's demo sets (text beside Tables 1 and 2).
PAPER_DEMO_SUCCESS = {("push", "high"): 0.996, ("pick_and_place", "high"): 0.985,
                      ("push", "low"): 0.587, ("pick_and_place", "low"): 0.529}

# Figure 14's colours: "The blue, cyan, black, and green curves represent ... lambda ... 1, 5, 10, and 0".
LAMBDA_COLOR = {"0": "green", "1": "blue", "5": "darkturquoise", "10": "black"}
# Figures 6-13 name no colours; these avoid the demo line's green.
GRID_COLORS = ("tab:blue", "tab:orange", "tab:red", "tab:purple", "tab:brown")
RATIOS = ("7:1", "3:1", "1:1", "1:3", "1:7")  # the ratio grid of Figures 10-13, demos first
COUNTS = (20, 200, 2000, 20000)  # Figures 6-9
LAMBDAS = ("0", "1", "5", "10")  # Figures 14-15
# The action loss the runs trained with (caher.agent.actor_loss, the HER code's action_l2 form), for the captions
# of Figures 14-15: eq. 17 writes lambda * pi(s)^2, which per sample could be read as lambda * ||pi(s)||^2.
ACTION_LOSS_FORM = ("Action loss as it ran: λ · mean(π(s)²) over the batch and the 4 action dimensions, i.e. λ/4 · ‖π(s)‖² "
                    "per sample (the HER code's action_l2), not eq. 17's λ · ‖π(s)‖² per sample.")


@dataclass(frozen=True)
class Figure:
    num: int
    kind: str  # methods | count | ratio | trajectory | speed | smoothness (beyond the paper)
    experiment: str  # the caher.experiment grid whose runs it draws
    task: str
    quality: str
    caption: str  # the paper's caption

    @property
    def name(self) -> str:
        suffix = {"methods": "", "count": "_count", "ratio": "_ratio"}.get(self.kind, "")
        if self.kind in ("trajectory", "speed", "smoothness"):
            return f"fig{self.num:02d}_{self.task}_{self.kind}"
        return f"fig{self.num:02d}_{self.task}_{self.quality}{suffix}"


FIGURES = (
    Figure(2, "methods", "table1", "push", "high",
           "Learning curves of the push task with demonstrations of high success rate."),
    Figure(3, "methods", "table1", "pick_and_place", "high",
           "Learning curves of the pick-and-place task with demonstrations of high success rate."),
    Figure(4, "methods", "table2", "push", "low",
           "Learning curves of the push task with demonstrations of low success rate."),
    Figure(5, "methods", "table2", "pick_and_place", "low",
           "Learning curves of the pick-and-place task with demonstrations of low success rate."),
    Figure(6, "count", "demos", "push", "high",
           "Learning curves of the push task using different number of demonstrations of high success rate."),
    Figure(7, "count", "demos", "pick_and_place", "high",
           "Learning curves of the pick-and-place task using different number of demonstrations of high success rate."),
    Figure(8, "count", "demos", "push", "low",
           "Learning curves of the push task using different number of demonstrations of low success rate."),
    Figure(9, "count", "demos", "pick_and_place", "low",
           "Learning curves of the pick-and-place task using different number of demonstrations of low success rate."),
    Figure(10, "ratio", "ratio", "push", "high", "Learning curves of the push task using different sampling ratios "
           "between demonstrations of high success rate and experiences."),
    Figure(11, "ratio", "ratio", "pick_and_place", "high", "Learning curves of the pick-and-place task using different "
           "sampling ratios between demonstrations of high success rate and experiences."),
    Figure(12, "ratio", "ratio", "push", "low", "Learning curves of the push task using different sampling ratios "
           "between demonstrations of low success rate and experiences."),
    Figure(13, "ratio", "ratio", "pick_and_place", "low", "Learning curves of the pick-and-place task using different "
           "sampling ratios between demonstrations of low success rate and experiences."),
    Figure(14, "trajectory", "lambda", "pick_and_place", "high", "Motion trajectories of the object."),
    Figure(15, "speed", "lambda", "pick_and_place", "high", "Linear velocity curves of the object."),
    Figure(14, "smoothness", "lambda", "pick_and_place", "high",
           "Beyond the paper: the object's smoothness and the action jitter per λ (Figures 14-15 as numbers)."),
)

# The make target that fills each grid (named in error messages and in the index for missing figures).
MAKE_TARGET = {"table1": "reproduce-table1", "table2": "reproduce-table2", "demos": "sweep-demos",
               "ratio": "sweep-ratio", "lambda": "sweep-lambda"}
