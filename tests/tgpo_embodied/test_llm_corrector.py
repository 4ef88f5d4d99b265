"""TGPO's LLM trace corrector over a real HTTP endpoint: what it sends (instruction, scene, the verifier's
feedback, the failed trace), what it reads back, and the corrected trace forced into the second rollout."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.verifier import Verifier
from tgpo_embodied.llm.client import ChatClient
from tgpo_embodied.llm.server import Generated, start_in_thread
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.learned import LearnedPolicy
from tgpo_embodied.policy.models import load_model
from tgpo_embodied.policy.reference import ReferencePolicy
from tgpo_embodied.task import load_tasks
from tgpo_embodied.training.config import ConfigError
from tgpo_embodied.training.llm_corrector import LLMTraceCorrector, numbered_steps
from tgpo_embodied.training.rl import make_corrector
from tgpo_embodied.training.rl_config import rl_config_from_dict
from tgpo_embodied.training.rollouts import GroupLayout, RolloutEngine, RolloutSettings
from tgpo_embodied.training.trace_correction import CorrectionRequest, read_trace

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "checkpoints" / "tgpo-tiny-sft"


class TraceImprover:
    """A backend that answers every correction with the oracle's trace for the instruction it is sent (an LLM
    that knows the answer), or with a fixed reply."""

    name = "improver"

    def __init__(self, tasks, verifier, fixed: str | None = None):
        self.oracle, self.fixed, self.sent = ReferencePolicy(verifier), fixed, []
        self.tasks = {t.instruction.strip(): t for t in tasks}

    def complete(self, messages, *, temperature, max_tokens, seed, stop):
        self.sent.append(messages)
        user = messages[-1]["content"]
        if self.fixed is not None or not user.startswith("Instruction: "):
            return Generated(self.fixed or "OK", 5, 1, "stop")
        task = self.tasks[user.split("\n", 1)[0].removeprefix("Instruction: ")]
        answer = self.oracle.propose(PolicyRequest(task.instruction, task.scene, task.goal))
        steps = read_trace(answer)
        return Generated("Here is the corrected trace:\n" + "\n".join(f"{i}. {s}" for i, s in
                                                                       enumerate(steps, 1)), 50, 20, "stop")


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, example_tasks) -> Path:
    return example_tasks(tmp_path_factory.mktemp("llmcorr"), 6)


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


@pytest.fixture
def serve():
    servers = []

    def start(backend):
        servers.append(start_in_thread(backend))
        return servers[-1]

    yield start
    for server in servers:
        server.shutdown()
        server.server_close()


WRONG = """### Task Decomposition ###
1. Turn_on_table_lamp_15

### Subgoal Grounding ###
1. Turn_on_table_lamp_15
   Subtask goal: ['(is_powered_on table_lamp_15)']
   Implicitly related object: []
"""


def test_numbered_steps_are_read_with_or_without_the_header():
    assert numbered_steps("### Task Decomposition ###\n1. Open_fridge_3\n2. Pick_up_milk_4_from_fridge_3\n") == \
        ["Open_fridge_3", "Pick_up_milk_4_from_fridge_3"]
    assert numbered_steps("Sure!\n1) Open_fridge_3.\n2. Pick_up_milk_4_from_fridge_3\n") == \
        ["Open_fridge_3", "Pick_up_milk_4_from_fridge_3"]
    assert numbered_steps("I cannot help with that.") == []


def test_the_corrector_sends_the_feedback_and_forces_the_improved_trace(serve, data_dir, verifier):
    task = load_tasks(data_dir / "train.jsonl")[0]
    improver = TraceImprover([task], verifier)
    corrector = LLMTraceCorrector(ChatClient(serve(improver).url, "improver", max_retries=0))
    result = verifier.verify(task.scene, WRONG, task.goal)
    assert result.reward < 1.0
    request = CorrectionRequest.from_verification(task.instruction, task.scene, task.goal, WRONG, result)
    corrected = corrector.correct(request)
    oracle = read_trace(ReferencePolicy(verifier).propose(PolicyRequest(task.instruction, task.scene, task.goal)))
    assert corrected is not None and corrected.steps == oracle and corrected.edits[0].kind == "rewrite"
    assert corrected.forced_prefix.startswith("### Task Decomposition ###\n1. ")
    user = improver.sent[-1][-1]["content"]
    assert task.instruction.strip() in user and "1. Turn_on_table_lamp_15" in user      # the failed trace
    assert "Goal conditions still unmet:" in user and "Scene graph:" in user             # the reviewer's view


def test_a_reply_without_steps_or_the_same_trace_corrects_nothing(serve, data_dir, verifier):
    task = load_tasks(data_dir / "train.jsonl")[0]
    result = verifier.verify(task.scene, WRONG, task.goal)
    request = CorrectionRequest.from_verification(task.instruction, task.scene, task.goal, WRONG, result)
    for reply in ("I am not sure what to do.", "1. Turn_on_table_lamp_15"):
        server = serve(TraceImprover([task], verifier, fixed=reply))
        assert LLMTraceCorrector(ChatClient(server.url, "improver", max_retries=0)).correct(request) is None


@pytest.mark.skipif(not (BASE / "config.json").is_file(), reason="no shipped tiny checkpoint")
def test_rollouts_force_the_llm_corrected_trace(serve, data_dir, verifier):
    tasks = load_tasks(data_dir / "train.jsonl")
    base = load_model(BASE)
    corrector = LLMTraceCorrector(ChatClient(serve(TraceImprover(tasks, verifier)).url, "improver"))
    engine = RolloutEngine(LearnedPolicy.from_model(base.model, base.tokenizer, "tiny"), verifier,
                           RolloutSettings(layout=GroupLayout(free=4, corrected=2), max_new_tokens=384),
                           corrector=corrector)
    rollouts = engine.run([(g * 6 + s, t) for g, t in enumerate(tasks[:4]) for s in range(6)], seed=5)
    corrected = [r for r in rollouts if r.kind == "corrected"]
    assert corrected, "some free rollout fails on these tasks and gets a corrected trace"
    for r in corrected:
        forced = base.tokenizer.decode(r.completion_ids[:r.forced_tokens])
        assert r.text.startswith(forced) and r.forced_tokens < len(r.completion_ids)
    free = [r for r in rollouts if r.kind == "free"]
    assert sum(r.reward for r in corrected) / len(corrected) > sum(r.reward for r in free) / len(free)


def test_an_llm_corrector_needs_an_endpoint_that_answers(tmp_path):
    fields = {"model": str(BASE), "corrector": "llm"}
    with pytest.raises(ConfigError, match="needs llm_url"):
        rl_config_from_dict(fields).validate()
    with pytest.raises(ConfigError, match="corrector must be one of"):
        rl_config_from_dict({**fields, "corrector": "oracle"}).validate()
    from tgpo_embodied.training.rl import TrainingError

    cfg = rl_config_from_dict({**fields, "llm_url": "http://127.0.0.1:9/v1", "llm_model": "m",
                               "llm_timeout_s": 2})
    with pytest.raises(TrainingError, match="corrector: llm: cannot reach the LLM endpoint"):
        make_corrector(cfg, None)
