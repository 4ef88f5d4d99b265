"""The OpenAI-compatible client and the local server, over real HTTP on a free loopback port: replies, the
response cache, retries on 503, time-outs on a stalled server, clear errors, and an LLM as the policy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from planner.goals import GoalSpec
from planner.verifier import Verifier
from tgpo_embodied.evaluation import evaluate_task
from tgpo_embodied.llm.client import ChatClient, LLMError, api_key_from_env
from tgpo_embodied.llm.server import Generated, Overloaded, TransformersBackend, start_in_thread
from tgpo_embodied.policy.llm_policy import LLMPolicy
from tgpo_embodied.task import Task

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
TINY = REPO / "checkpoints" / "tgpo-tiny-sft"

LAMP_ANSWER = """### Task Decomposition ###
1. Turn_on_floor_lamp_8

### Subgoal Grounding ###
1. Turn_on_floor_lamp_8
   Subtask goal: ['(is_powered_on floor_lamp_8)']
   Implicitly related object: []
"""


class Scripted:
    """A backend that answers from a script: text, an `Overloaded` to raise, or seconds to stall first."""

    name = "scripted"

    def __init__(self, *script):
        self.script, self.calls, self.seen = list(script), 0, []

    def complete(self, messages, *, temperature, max_tokens, seed, stop):
        self.calls += 1
        self.seen.append({"messages": messages, "temperature": temperature, "max_tokens": max_tokens, "seed": seed})
        step = self.script.pop(0) if len(self.script) > 1 else self.script[0]
        if isinstance(step, Exception):
            raise step
        if isinstance(step, (int, float)):
            time.sleep(step)
            step = LAMP_ANSWER
        return Generated(step, prompt_tokens=11, completion_tokens=7, finish_reason="stop")


@pytest.fixture
def serve():
    servers = []

    def start(backend):
        server = start_in_thread(backend)
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.shutdown()
        server.server_close()


MESSAGES = [{"role": "system", "content": "You plan."}, {"role": "user", "content": "Switch on the floor lamp."}]


def test_a_reply_comes_back_through_the_real_client_and_a_repeat_is_read_from_the_cache(serve, tmp_path):
    backend = Scripted(LAMP_ANSWER)
    server = serve(backend)
    client = ChatClient(server.url, "scripted", cache_dir=tmp_path / "cache")
    reply = client.chat(MESSAGES, temperature=0.0, max_tokens=300, seed=3)
    assert reply.text == LAMP_ANSWER and not reply.cached
    assert (reply.prompt_tokens, reply.completion_tokens, reply.finish_reason) == (11, 7, "stop")
    assert backend.seen[0] == {"messages": MESSAGES, "temperature": 0.0, "max_tokens": 300, "seed": 3}
    again = ChatClient(server.url, "scripted", cache_dir=tmp_path / "cache").chat(MESSAGES, max_tokens=300, seed=3)
    assert again.cached and again.text == LAMP_ANSWER and backend.calls == 1     # no second call
    client.chat(MESSAGES, max_tokens=300, seed=4)                                 # another seed is another request
    assert backend.calls == 2 and client.stats.to_dict() == {"calls": 2, "cached": 0, "prompt_tokens": 22,
                                                             "completion_tokens": 14}
    assert not list((tmp_path / "cache").glob(".*.tmp"))                          # written whole


def test_many_requests_are_answered_in_order_within_the_concurrency_limit(serve):
    backend = Scripted("a")
    client = ChatClient(serve(backend).url, "scripted", concurrency=3)
    replies = client.chat_many([[{"role": "user", "content": str(i)}] for i in range(6)])
    assert [r.text for r in replies] == ["a"] * 6 and backend.calls == 6
    assert sorted(s["messages"][0]["content"] for s in backend.seen) == [str(i) for i in range(6)]


def test_an_overloaded_server_is_retried_with_back_off(serve):
    backend = Scripted(Overloaded("busy"), Overloaded("busy"), LAMP_ANSWER)
    reply = ChatClient(serve(backend).url, "scripted", max_retries=3).chat(MESSAGES)
    assert reply.text == LAMP_ANSWER and backend.calls == 3


def test_a_stalled_server_is_a_clear_time_out(serve):
    client = ChatClient(serve(Scripted(3.0)).url, "scripted", timeout_s=0.5, max_retries=0)
    with pytest.raises(LLMError, match=r"did not answer within 0\.5 s"):
        client.chat(MESSAGES)


def test_errors_name_the_endpoint_and_the_problem(serve):
    server = serve(Scripted(LAMP_ANSWER))
    with pytest.raises(LLMError, match="HTTP 404: model 'gpt-x' is not served here"):
        ChatClient(server.url, "gpt-x", max_retries=0).chat(MESSAGES)
    with pytest.raises(LLMError, match=r"cannot reach the LLM endpoint http://127\.0\.0\.1:9/v1"):
        ChatClient("http://127.0.0.1:9/v1", "m", max_retries=0, timeout_s=2).chat(MESSAGES)
    with pytest.raises(LLMError, match="not an http"):
        ChatClient("localhost:8000", "m")
    failing = serve(Scripted(RuntimeError("out of memory")))
    with pytest.raises(LLMError, match="HTTP 500: generation failed: RuntimeError: out of memory"):
        ChatClient(failing.url, "scripted", max_retries=0).chat(MESSAGES)


def _post(url: str, body: bytes) -> tuple[int, dict]:
    request = urllib.request.Request(url + "/chat/completions", data=body, method="POST",
                                     headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def test_the_server_rejects_malformed_requests_with_the_reason(serve):
    url = serve(Scripted(LAMP_ANSWER)).url
    cases = [(b"{not json", "not JSON"), (b'{"model": "scripted"}', "'messages' must be a non-empty list"),
             (b'{"model": "scripted", "messages": [{"role": "robot", "content": "x"}]}', "messages[0]"),
             (b'{"model": "scripted", "messages": [{"role": "user", "content": "x"}], "stream": true}',
              "streaming"),
             (b'{"model": "scripted", "messages": [{"role": "user", "content": "x"}], "max_tokens": 0}',
              "max_tokens")]
    for body, reason in cases:
        status, reply = _post(url, body)
        assert status == 400 and reason in reply["error"]["message"], (body, reply)
    with urllib.request.urlopen(url + "/models", timeout=10) as response:
        assert json.loads(response.read())["data"][0]["id"] == "scripted"


def test_an_api_key_is_read_from_the_named_environment_variable_only(monkeypatch):
    monkeypatch.delenv("TGPO_TEST_KEY", raising=False)
    with pytest.raises(LLMError, match="TGPO_TEST_KEY is not set"):
        api_key_from_env("TGPO_TEST_KEY")
    monkeypatch.setenv("TGPO_TEST_KEY", "sk-test")
    assert api_key_from_env("TGPO_TEST_KEY") == "sk-test" and api_key_from_env(None) == "not-needed"


def test_an_llm_policy_is_scored_by_the_verifier_as_it_answers(serve, scene, tmp_path):
    backend = Scripted(LAMP_ANSWER, "I would turn on the lamp.")
    policy = LLMPolicy(ChatClient(serve(backend).url, "scripted", cache_dir=tmp_path))
    assert policy.name == "openai:scripted" and not policy.is_oracle
    goal = GoalSpec.from_json(["(is_powered_on floor_lamp_8)"])
    with Verifier() as verifier:
        good = evaluate_task(Task("lamp", "easy", "Switch on the floor lamp.", scene, goal), policy, verifier, 0)
        bad = evaluate_task(Task("lamp2", "easy", "Light, please.", scene, goal), policy, verifier, 0)
    assert good.sr == 1.0 and good.output == LAMP_ANSWER
    assert bad.sr == 0.0 and bad.errors    # prose is not a plan: scored 0 with the parser's reason
    sent = backend.seen[0]["messages"]
    assert sent[0]["role"] == "system" and "Switch on the floor lamp." in sent[1]["content"]
    assert "floor_lamp_8" in sent[1]["content"]   # the scene graph is in the prompt; the goal is not
    assert "is_powered_on floor_lamp_8" not in sent[1]["content"]


@pytest.mark.skipif(not (TINY / "config.json").is_file(), reason="no shipped tiny checkpoint")
def test_a_served_checkpoint_answers_a_real_request_through_tgpo_plan(serve, scene, tmp_path, capsys):
    from tgpo_embodied.cli import main

    server = serve(TransformersBackend(TINY))
    code = main(["plan", "--policy", "openai:tgpo-tiny-sft", "--llm-url", server.url, "--llm-cache",
                 str(tmp_path), "--scene", str(EXAMPLES / "coffee_scene.json"), "--instruction",
                 "Switch on the floor lamp.", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == 0 and result["policy"] == "openai:tgpo-tiny-sft"
    assert "### Task Decomposition ###" in result["output"]     # the trained format, written by the served model
    with Verifier() as verifier:   # scored as it came: the same verdict as verifying the served text directly
        direct = verifier.verify(scene, result["output"], None)
    assert (result["verification"]["parsed"], result["verification"]["feasible"]) == (direct.parsed, direct.feasible)


def test_the_commands_say_what_an_llm_policy_needs(capsys):
    from tgpo_embodied.cli import main

    scene = str(EXAMPLES / "coffee_scene.json")
    assert main(["plan", "--policy", "openai:gpt-x", "--scene", scene, "--instruction", "x"]) == 2
    assert "needs --llm-url URL" in capsys.readouterr().err
    assert main(["plan", "--policy", "openai:gpt-x", "--llm-url", "http://127.0.0.1:9/v1", "--llm-retries", "0",
                 "--scene", scene, "--instruction", "x"]) == 2
    assert "cannot reach the LLM endpoint http://127.0.0.1:9/v1" in capsys.readouterr().err


@pytest.mark.skipif(not (TINY / "config.json").is_file(), reason="no shipped tiny checkpoint")
def test_tgpo_llm_serve_starts_answers_and_stops():
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen([sys.executable, "-m", "tgpo_embodied.cli", "llm", "serve", "--model", str(TINY),
                                "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                               env=env, cwd=REPO)
    try:
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.append(process.stdout.readline()), daemon=True)
        reader.start()
        reader.join(timeout=120)
        assert lines and "serving model 'tgpo-tiny-sft' at http://127.0.0.1:" in lines[0], lines
        url = lines[0].split(" at ")[1].split(" ")[0]
        reply = ChatClient(url, "tgpo-tiny-sft", max_retries=0).chat(MESSAGES, max_tokens=16)
        assert reply.completion_tokens >= 1
    finally:
        process.terminate()
        process.wait(timeout=30)
