"""The prompt gate's HTTP backend against a real HTTP server on loopback.

The server this test starts stands in for the remote language model (no network model can run
here): it speaks the OpenAI chat-completions protocol and answers from a script, so the test
checks the real client, the prompt, the reply parsing, the cache and the fallbacks.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from lilac_robot.errors import UserInputError
from lilac_robot.language.gates import LearnedGate
from lilac_robot.language.prompt_gate import OpenAICompatibleBackend, PromptGate, parse_answer


class _StandInModel:
    """Replies by keyword of the utterance in the prompt's last line; records every request."""

    def __init__(self) -> None:
        self.requests: list[dict] = []

    def reply(self, body: dict) -> tuple[int, bytes, float]:
        self.requests.append(body)
        utterance = body["messages"][0]["content"].rsplit("Utterance:", 1)[1].split("\n")[0].strip()
        if "slow" in utterance:
            return 200, b"", 2.0
        if "garbled" in utterance:
            return 200, json.dumps({"choices": [{"message": {"content": "I am not sure what you mean"}}]}).encode(), 0.0
        if "broken" in utterance:
            return 500, b"internal error", 0.0
        answer = "correction" if "left" in utterance else "In-between." if "lower" in utterance else " instruction"
        return 200, json.dumps({"choices": [{"message": {"role": "assistant", "content": answer}}]}).encode(), 0.0


@pytest.fixture()
def server() -> Iterator[tuple[str, _StandInModel]]:
    model = _StandInModel()

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # noqa: N802 -- http.server's naming
            assert self.path == "/v1/chat/completions"
            assert self.headers["Authorization"] == "Bearer test-key"
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            status, payload, delay = model.reply(body)
            time.sleep(delay)
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.end_headers()
            self.wfile.write(payload)

        def log_message(self, *args: object) -> None:
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/v1", model
    httpd.shutdown()
    httpd.server_close()


def _fallback() -> LearnedGate:
    # A learned gate that always says 0.5, so a fallback is recognisable.
    return LearnedGate(np.zeros((4, 3), dtype=np.float32), np.array([-1e4, 0.0, -1e4], dtype=np.float32))


def _gate(url: str, timeout_s: float = 5.0) -> PromptGate:
    return PromptGate(OpenAICompatibleBackend(url, "stand-in", api_key="test-key", timeout_s=timeout_s), _fallback())


def test_answers_map_to_alpha_at_temperature_zero(server) -> None:
    url, model = server
    gate = _gate(url)
    embedding = np.zeros(4, dtype=np.float32)
    assert gate.alpha("put the banana in the basket", embedding, "") == 1.0
    assert gate.alpha("no, to the left", embedding, "") == 0.0
    assert gate.alpha("lower the bowl", embedding, "") == 0.5
    assert all(r["temperature"] == 0 and r["model"] == "stand-in" for r in model.requests)
    assert "Answer:" in model.requests[0]["messages"][0]["content"]


def test_answers_are_cached_per_utterance(server) -> None:
    url, model = server
    gate = _gate(url)
    for _ in range(3):
        gate.alpha("no, to the left", np.zeros(4, dtype=np.float32), "")
    assert len(model.requests) == 1


@pytest.mark.parametrize("utterance", ["garbled request", "broken request", "slow request"])
def test_malformed_replies_errors_and_timeouts_fall_back_to_learned(server, utterance: str) -> None:
    url, _ = server
    gate = _gate(url, timeout_s=0.3)
    started = time.perf_counter()
    assert gate.alpha(utterance, np.zeros(4, dtype=np.float32), "") == 0.5
    assert gate.last_fallback_reason is not None
    assert time.perf_counter() - started < 1.5
    assert utterance not in gate.cache  # a failure is retried next time, not remembered


def test_unreachable_endpoint_falls_back() -> None:
    gate = _gate("http://127.0.0.1:9/v1", timeout_s=0.3)
    assert gate.alpha("anything", np.zeros(4, dtype=np.float32), "") == 0.5


def test_missing_endpoint_configuration_is_one_sentence(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("LILAC_PROMPT_URL", raising=False)
    monkeypatch.delenv("LILAC_PROMPT_MODEL", raising=False)
    with pytest.raises(UserInputError, match="--prompt-url"):
        OpenAICompatibleBackend()


@pytest.mark.parametrize(
    ("reply", "alpha"), [("instruction", 1.0), ("Correction.", 0.0), ("in between", 0.5), ("IN-BETWEEN", 0.5), ("maybe", None), ("", None)]
)
def test_parse_answer(reply: str, alpha: float | None) -> None:
    assert parse_answer(reply) == alpha
