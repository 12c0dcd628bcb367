"""The `prompt` alpha gate: the paper's few-shot language-model prompt (its Appendix A).

A language model is asked whether an utterance can be carried out without knowing anything about
the environment, with three hand-written examples, at temperature 0. Its one-word answer maps to
alpha: "instruction" -> 1, "in-between" -> 0.5, "correction" -> 0. Answers are cached per
utterance. A backend error, a timeout or a reply naming none of the three words falls back to the
`learned` gate, and the reason is logged (and kept in `last_fallback_reason`).

Backends (`PromptBackend`: prompt text -> reply text):
* `OpenAICompatibleBackend`: POST {url}/chat/completions of any OpenAI-compatible server. URL,
  model and key come from arguments or the environment: LILAC_PROMPT_URL, LILAC_PROMPT_MODEL,
  LILAC_PROMPT_API_KEY (else OPENAI_API_KEY). Standard library only (urllib).
* `TransformersBackend`: a local causal language model loaded with transformers from a folder,
  greedy decoding of a few tokens.
"""

from __future__ import annotations

import json
import logging
import os
import re
import urllib.error
import urllib.request
from pathlib import Path
from typing import Final, Protocol

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.language.gates import AlphaGate

log = logging.getLogger(__name__)

PROMPT_TEMPLATE: Final[str] = """\
A person is steering a robot arm and says something to it. Decide whether the robot can carry it \
out without knowing anything about its surroundings.
Answer "instruction" if it needs to know where objects in the scene are, "correction" if it only \
names a motion relative to the person, and "in-between" if it needs a little of both.

Utterance: put the banana in the basket
Answer: instruction

Utterance: no, more to the left
Answer: correction

Utterance: lower the bowl a little
Answer: in-between

Utterance: {utterance}
Answer:"""

ANSWER_ALPHA: Final[dict[str, float]] = {"instruction": 1.0, "in-between": 0.5, "correction": 0.0}
_ANSWER_PATTERN: Final[re.Pattern[str]] = re.compile(r"\b(instruction|in[\s-]?between|correction)\b", re.IGNORECASE)
DEFAULT_TIMEOUT_S: Final[float] = 10.0


class PromptBackend(Protocol):
    """Completes a prompt at temperature 0; raises on transport errors."""

    description: str

    def complete(self, prompt: str) -> str:
        """The model's reply text."""
        ...


def parse_answer(reply: str) -> float | None:
    """alpha named by the first of instruction / in-between / correction in `reply`, else None."""
    match = _ANSWER_PATTERN.search(reply or "")
    if match is None:
        return None
    word = match.group(1).lower()
    return ANSWER_ALPHA["in-between" if word.startswith("in") and word != "instruction" else word]


class OpenAICompatibleBackend:
    """Chat completions over HTTP (temperature 0, a few tokens)."""

    def __init__(
        self, url: str | None = None, model: str | None = None, api_key: str | None = None, timeout_s: float = DEFAULT_TIMEOUT_S
    ) -> None:
        url = url or os.environ.get("LILAC_PROMPT_URL")
        model = model or os.environ.get("LILAC_PROMPT_MODEL")
        if not url or not model:
            raise UserInputError(
                "the prompt gate needs an endpoint URL and a model name; pass --prompt-url and --prompt-model or set LILAC_PROMPT_URL and LILAC_PROMPT_MODEL"
            )
        self.url = url.rstrip("/") + "/chat/completions"
        self.model = model
        self.api_key = api_key or os.environ.get("LILAC_PROMPT_API_KEY") or os.environ.get("OPENAI_API_KEY")
        self.timeout_s = timeout_s
        self.description = f"{model} at {url}"

    def complete(self, prompt: str) -> str:
        """POST the prompt as one user message; return choices[0].message.content."""
        body = json.dumps(
            {"model": self.model, "messages": [{"role": "user", "content": prompt}], "temperature": 0, "max_tokens": 8}
        ).encode()
        headers = {"Content-Type": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        request = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
        with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
            payload = json.loads(response.read().decode("utf-8"))
        return str(payload["choices"][0]["message"]["content"])


class TransformersBackend:
    """A local causal LM (transformers) from a folder; greedy decoding of `max_new_tokens`."""

    def __init__(self, model_path: str | Path, max_new_tokens: int = 4) -> None:
        from transformers import AutoModelForCausalLM, AutoTokenizer

        path = Path(model_path)
        if not path.is_dir():
            raise UserInputError(f"the local prompt model {path} is not a folder; give the folder of a transformers causal language model")
        self.tokenizer = AutoTokenizer.from_pretrained(str(path), local_files_only=True)
        self.model = AutoModelForCausalLM.from_pretrained(str(path), local_files_only=True).eval()
        self.max_new_tokens = max_new_tokens
        self.description = f"local model {path}"

    def complete(self, prompt: str) -> str:
        """Greedy continuation of `prompt` (temperature 0)."""
        import torch

        inputs = self.tokenizer(prompt, return_tensors="pt")
        with torch.no_grad():
            output = self.model.generate(
                **inputs, max_new_tokens=self.max_new_tokens, do_sample=False, pad_token_id=self.tokenizer.eos_token_id
            )
        return str(self.tokenizer.decode(output[0, inputs["input_ids"].shape[1] :], skip_special_tokens=True))


class PromptGate:
    """alpha from a few-shot prompt to a language model, cached, with the learned gate as fallback."""

    name = "prompt"

    def __init__(self, backend: PromptBackend, fallback: AlphaGate) -> None:
        self.backend = backend
        self.fallback = fallback
        self.cache: dict[str, float] = {}
        self.last_fallback_reason: str | None = None

    def alpha(self, utterance: str, embedding: np.ndarray, exemplar: str) -> float:
        """The model's answer for `utterance` (cached), or the fallback gate's when it fails."""
        if utterance in self.cache:
            return self.cache[utterance]
        try:
            reply = self.backend.complete(PROMPT_TEMPLATE.format(utterance=utterance))
        except (OSError, urllib.error.URLError, TimeoutError, ValueError, KeyError, IndexError, TypeError) as error:
            return self._fall_back(utterance, embedding, exemplar, f"{self.backend.description} failed: {error}")
        alpha = parse_answer(reply)
        if alpha is None:
            return self._fall_back(
                utterance, embedding, exemplar, f"{self.backend.description} replied {reply[:80]!r}, which names no category"
            )
        self.last_fallback_reason = None
        self.cache[utterance] = alpha
        return alpha

    def _fall_back(self, utterance: str, embedding: np.ndarray, exemplar: str, reason: str) -> float:
        self.last_fallback_reason = reason
        log.warning("prompt gate: %s; using the %s gate for %r", reason, self.fallback.name, utterance)
        return self.fallback.alpha(utterance, embedding, exemplar)
