"""Training protocols: the records of ``scenarios/protocols/*.toml``, loaded and validated.

A protocol is a list of stages, each a scenario trained for some epochs of some steps with an
epsilon schedule that starts again at the stage's first epoch; one Q-table is carried through
all stages. Beside the stages it names the learning rule, the environment's options, the
greedy evaluation, the co-training schedule of predator-prey, the rollout refinement (see
:mod:`marl_robobo.experiments.refinement`) and the domain randomization of training (see
:mod:`marl_robobo.sim.reality`; evaluation runs nominally).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from marl_robobo.envs.options import ENV_CLASSES, check_env_options
from marl_robobo.experiments.refinement import RefineSpec
from marl_robobo.experiments.runs import SINGLE, check_plain_name
from marl_robobo.learning.schedules import make_schedule
from marl_robobo.sim.reality import RealityRanges, builtin_profiles, load_reality
from marl_robobo.sim.scenario import ScenarioError, builtin_file, builtin_names, builtin_scenarios, load_scenario, parse_record, read_text_file, read_toml

ENVS = {task: cls for task, cls in ENV_CLASSES.items() if task != "predator_prey"}  # the single-robot tasks


@dataclass(frozen=True)
class EpsilonSpec:
    kind: Literal["linear", "exponential", "constant"] = "linear"
    start: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0, "strict": False})
    end: float = field(default=0.1, metadata={"min": 0.0, "max": 1.0, "strict": False})
    step: float = field(default=0.1, metadata={"min": 0.0, "strict": False})  # linear: drop per epoch
    decay: float = field(default=0.8, metadata={"min": 0.0, "max": 1.0, "strict": False})  # exponential: factor per epoch

    def schedule(self):
        if self.kind == "linear":
            return make_schedule("linear", start=self.start, end=self.end, step=self.step)
        if self.kind == "exponential":
            return make_schedule("exponential", start=self.start, end=self.end, decay=self.decay)
        return make_schedule("constant", value=self.start)


@dataclass(frozen=True)
class StageSpec:
    scenario: str
    epochs: int = field(metadata={"min": 0, "strict": True})
    steps: int = field(metadata={"min": 0, "strict": True})
    epsilon: EpsilonSpec = EpsilonSpec()


@dataclass(frozen=True)
class LearningSpec:
    algorithm: Literal["q_learning", "sarsa"] = "q_learning"
    alpha: float = 0.1
    gamma: float = 0.9
    update_rule: Literal["standard", "paper_literal"] = "standard"
    trace_decay: float = 0.0  # SARSA(lambda)'s lambda, 0 to 1 (0: one-step SARSA); sarsa only


@dataclass(frozen=True)
class EvaluationSpec:
    scenarios: tuple[str, ...] = ()
    episodes: int = field(default=3, metadata={"min": 0, "strict": True})
    steps: int = field(default=1000, metadata={"min": 0, "strict": True})
    # A procedural scenario above is evaluated on this many of its held-out maps (0: on maps
    # drawn as in training).
    held_out_maps: int = field(default=0, metadata={"min": 0, "strict": False})
    # A single-robot table is evaluated greedily and, with an epsilon, also dithering: a
    # uniformly random action at this share of the steps (the policy "learned_eps<epsilon>").
    epsilon: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0, "strict": False})

    def maps(self) -> list[str]:
        """The scenarios evaluated on, procedural ones as their held-out maps."""
        from marl_robobo.sim.mapgen import with_held_out

        return with_held_out(self.scenarios, self.held_out_maps)


@dataclass(frozen=True)
class CoTrainingSpec:
    """Who learns when predator and prey both learn: all at once, or one side at a time
    for ``period`` epochs while the other side's policy stays frozen (greedy, no updates)."""

    schedule: Literal["simultaneous", "alternating"] = "simultaneous"
    period: int = field(default=1, metadata={"min": 0, "strict": True})
    first: Literal["predator", "prey"] = "predator"
    # Every this many epochs, both sides' tables are kept in snapshots/epoch<k>/ (0: none): the
    # checkpoints that `marl-robobo crossplay` plays against each other.
    snapshot_every: int = field(default=0, metadata={"min": 0, "strict": False})


@dataclass(frozen=True)
class RandomizationSpec:
    """Domain randomization in training: every episode runs under ``profile`` with one value
    drawn, from the env's generator, in each range of ``ranges``
    (``{section: {field: [low, high]}}``, see :class:`~marl_robobo.sim.reality.RealityRanges`)."""

    profile: str = "nominal"
    ranges: dict = field(default_factory=dict)

    @property
    def active(self) -> bool:
        return self.profile != "nominal" or bool(self.ranges)

    def env_options(self) -> dict:
        """The environment options that train under it (none when it is off)."""
        return {"reality": self.profile, "reality_ranges": self.ranges} if self.active else {}


@dataclass(frozen=True)
class Protocol:
    name: str
    task: Literal["obstacle_avoidance", "foraging", "predator_prey"]
    stages: tuple[StageSpec, ...]
    description: str = ""
    learning: LearningSpec = LearningSpec()
    env: dict = field(default_factory=dict)  # options for the task's environment
    evaluation: EvaluationSpec = EvaluationSpec()
    cotraining: CoTrainingSpec = CoTrainingSpec()
    refine: RefineSpec = RefineSpec()
    randomization: RandomizationSpec = RandomizationSpec()
    source: str = field(default="<memory>", compare=False)

    @property
    def total_epochs(self) -> int:
        return sum(s.epochs for s in self.stages)

    def scaled(self, epochs: int | None = None, steps: int | None = None) -> "Protocol":
        """The same protocol with every stage cut to ``epochs`` epochs of ``steps`` steps (and
        the refinement's rollouts, its polish's too, to ``steps`` steps)."""
        stages = tuple(
            dataclasses.replace(s, epochs=epochs or s.epochs, steps=steps or s.steps) for s in self.stages
        )
        polish = dataclasses.replace(self.refine.polish, steps=steps or self.refine.polish.steps)
        refine = dataclasses.replace(self.refine, steps=steps or self.refine.steps, polish=polish)
        return dataclasses.replace(self, stages=stages, refine=refine)


def builtin_protocols() -> list[str]:
    """Names of the protocols shipped with the library."""
    return builtin_names("protocols")


def load_protocol(name_or_path: str | Path) -> Protocol:
    """A built-in protocol by name (see ``scenarios/protocols/``) or a protocol file by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        candidate = builtin_file("protocols", name_or_path)
        if not candidate.is_file():
            known = ", ".join(builtin_protocols())
            raise KeyError(f"no built-in protocol named {str(name_or_path)!r}; choose one of {known}")
        text, source = candidate.read_text(), f"protocols/{name_or_path}.toml"
    else:
        text, source = read_text_file(path, str(path)), str(path)
    protocol = dataclasses.replace(parse_record(Protocol, read_toml(text, source), source), source=source)
    check_protocol(protocol)
    return protocol


def check_protocol(protocol: Protocol) -> None:
    """Everything a run will need, checked before it starts: a plain name, scenarios that exist
    (stages and evaluation), the learning rates' ranges, env options the task's environment
    takes with values it accepts, and the randomization. (Epsilon stays within [0, 1] in every
    epoch by the bounds of :class:`EpsilonSpec`'s fields: start and end in [0, 1], a
    non-negative drop, a decay in [0, 1].)
    A :class:`~marl_robobo.sim.scenario.ScenarioError` names the file and the key."""
    source = protocol.source
    try:
        check_plain_name(protocol.name)
    except ValueError:
        raise ScenarioError(source, "name", "a plain name: letters, digits, '_', '.', '-', not starting with '.' or '-'",
                            protocol.name) from None  # fmt: skip
    if not protocol.stages:
        raise ScenarioError(source, "stages", "at least one stage")
    for where, name in [(f"stages[{i}].scenario", s.scenario) for i, s in enumerate(protocol.stages)] + \
            [(f"evaluation.scenarios[{i}]", n) for i, n in enumerate(protocol.evaluation.scenarios)] + \
            [(f"refine.scenarios[{i}]", n) for i, n in enumerate(protocol.refine.scenarios)] + \
            [(f"refine.polish.scenarios[{i}]", n) for i, n in enumerate(protocol.refine.polish.scenarios)]:  # fmt: skip
        try:
            load_scenario(name)
        except (KeyError, FileNotFoundError) as err:
            raise ScenarioError(source, where, "a built-in scenario (" + ", ".join(builtin_scenarios()) + ") or a .toml file",
                                name) from err  # fmt: skip
    alpha, gamma = protocol.learning.alpha, protocol.learning.gamma
    if not 0 < alpha <= 1:
        raise ScenarioError(source, "learning.alpha", "a learning rate in (0, 1]", alpha)
    if not 0 <= gamma <= 1:
        raise ScenarioError(source, "learning.gamma", "a discount in [0, 1]", gamma)
    trace_decay = protocol.learning.trace_decay
    if not 0 <= trace_decay <= 1:
        raise ScenarioError(source, "learning.trace_decay", "a trace decay (lambda) in [0, 1]", trace_decay)
    if trace_decay and (protocol.learning.algorithm != "sarsa" or protocol.learning.update_rule != "standard"):
        raise ScenarioError(source, "learning.trace_decay", "0 unless algorithm = \"sarsa\" with the standard update rule: "
                            "SARSA(lambda)'s traces", trace_decay)  # fmt: skip
    if protocol.evaluation.epsilon and protocol.task == "predator_prey":
        raise ScenarioError(source, "evaluation.epsilon", "none for predator-prey: a dithering evaluation is for the single-robot tasks",
                            protocol.evaluation.epsilon)  # fmt: skip
    for key, spec in (("refine", protocol.refine), ("refine.polish", protocol.refine.polish)):
        if spec.foraging_measure != RefineSpec.foraging_measure and protocol.task != "foraging":
            raise ScenarioError(source, f"{key}.foraging_measure", "the default (food_per_step): the measure is for foraging protocols",
                                spec.foraging_measure)  # fmt: skip
    try:
        load_reality(protocol.randomization.profile)
    except (KeyError, FileNotFoundError) as err:
        raise ScenarioError(source, "randomization.profile", "a reality profile: " + ", ".join(builtin_profiles()),
                            protocol.randomization.profile) from err  # fmt: skip
    RealityRanges.parse(protocol.randomization.ranges, source, "randomization.ranges")
    check_env_options(protocol.task, protocol.env, source)
    # the values, and the scenarios' fit to the task, as the environment checks them
    for scenario in dict.fromkeys([*(s.scenario for s in protocol.stages), *protocol.evaluation.scenarios, *protocol.refine.scenarios,
                                   *protocol.refine.polish.scenarios]):
        try:
            env = make_env(protocol, scenario, 1)
        except (ValueError, KeyError) as err:
            raise ScenarioError(source, "env", f"options the {protocol.task} environment accepts on {scenario} "
                                f"({err.args[0] if err.args else err})") from None  # fmt: skip
        agents = getattr(env, "possible_agents", None)
        env.close()
        if protocol.refine.active and agents is not None and agents != [refined_agent(protocol)]:
            raise ScenarioError(source, "refine", "no [refine] table where more than one robot learns: the chase's refinement is "
                                f"for one predator against scripted prey, and {scenario} has {', '.join(agents)}")  # fmt: skip


def refined_agent(protocol: Protocol) -> str:
    """The one learning robot a ``[refine]`` table refines: the predator of a chase against
    scripted prey (:func:`check_protocol` refuses any other chase), else the single robot."""
    return "predator_0" if protocol.task == "predator_prey" else SINGLE


def make_env(protocol: Protocol, scenario: str, max_steps: int, **kwargs):
    """The environment a protocol trains in: its task's, with its env options and randomization."""
    options = {**check_env_options(protocol.task, protocol.env, protocol.source), **protocol.randomization.env_options(), **kwargs}
    if protocol.task == "predator_prey":
        from marl_robobo.envs.predator_prey_v0 import parallel_env

        return parallel_env(scenario=scenario, max_cycles=max_steps, **options)
    return ENVS[protocol.task](scenario=scenario, max_steps=max_steps, **options)

