"""The project's one client of an OpenAI-compatible chat-completions endpoint (vLLM, llama.cpp, Ollama, a hosted
API, or `tgpo llm serve`).

What it adds to the `openai` package, which does the HTTP:
- time-outs per call and retries with exponential back-off on 408/409/429/5xx and dropped connections (the
  package's own retry loop, `max_retries`);
- errors that name the problem and the endpoint (`LLMError`): unreachable, timed out, refused (401/403/404 with
  the server's message), or a reply without text, never a traceback from deep in an HTTP library;
- a concurrency limit for many calls at once (`chat_many`);
- a response cache keyed by (endpoint, model, messages, seed, sampling parameters), one JSON file per reply,
  written atomically, so re-running an evaluation costs no calls;
- counts of calls, cached replies and tokens, for the reports (`ClientStats`).

An API key is read from an environment variable named by the caller (`--llm-key-env VAR`), never from a file in
the repository or the command line; a local server needs none.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: What a local server without keys is sent (the package requires some key).
NO_KEY = "not-needed"


class LLMError(RuntimeError):
    """A chat call that cannot give a reply; the message names the endpoint and what went wrong."""


@dataclass(frozen=True)
class ChatReply:
    """One reply: its text and what it cost."""

    text: str
    prompt_tokens: int = 0
    completion_tokens: int = 0
    finish_reason: str = ""
    #: Read from the response cache: no call was made.
    cached: bool = False


@dataclass
class ClientStats:
    """What a client has done, for the reports (calls and tokens are the paper's cost of a prompting baseline)."""

    calls: int = 0
    cached: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0

    def to_dict(self) -> dict[str, int]:
        return {"calls": self.calls, "cached": self.cached, "prompt_tokens": self.prompt_tokens,
                "completion_tokens": self.completion_tokens}


def cache_key(base_url: str, model: str, messages: Sequence[dict[str, str]], params: dict[str, Any]) -> str:
    """The response cache's key: everything that can change a reply."""
    item = {"url": base_url.rstrip("/"), "model": model, "messages": list(messages), "params": params}
    return hashlib.sha256(json.dumps(item, sort_keys=True).encode()).hexdigest()


@dataclass
class ResponseCache:
    """Replies on disk, one `<key>.json` per reply (written to a temporary file and renamed: a killed run leaves
    no half-written reply)."""

    folder: Path

    def get(self, key: str) -> ChatReply | None:
        path = self.folder / f"{key}.json"
        try:
            data = json.loads(path.read_text())
            return ChatReply(str(data["text"]), int(data.get("prompt_tokens", 0)),
                             int(data.get("completion_tokens", 0)), str(data.get("finish_reason", "")), cached=True)
        except (OSError, ValueError, KeyError, TypeError):
            return None   # absent or unreadable: asked again

    def put(self, key: str, reply: ChatReply) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{key}.json"
        tmp = path.with_name(f".{key}.{os.getpid()}.{threading.get_ident()}.tmp")
        tmp.write_text(json.dumps({"text": reply.text, "prompt_tokens": reply.prompt_tokens,
                                   "completion_tokens": reply.completion_tokens,
                                   "finish_reason": reply.finish_reason}))
        os.replace(tmp, path)   # atomic: a reader sees the old reply or the new one


def api_key_from_env(variable: str | None) -> str:
    """The API key in environment variable `variable` (None: no key, for a local server); LLMError when the
    variable is named but unset."""
    if not variable:
        return NO_KEY
    value = os.environ.get(variable)
    if not value:
        raise LLMError(f"the API key variable {variable} is not set in the environment (export {variable}=...)")
    return value


class ChatClient:
    """Chat completions from one model at one endpoint (`base_url`, e.g. `http://127.0.0.1:8000/v1`)."""

    def __init__(self, base_url: str, model: str, *, api_key: str = NO_KEY, timeout_s: float = 60.0,
                 max_retries: int = 3, concurrency: int = 4, cache_dir: str | Path | None = None) -> None:
        if not base_url.startswith(("http://", "https://")):
            raise LLMError(f"--llm-url {base_url!r}: not an http(s) URL (e.g. http://127.0.0.1:8000/v1)")
        if timeout_s <= 0 or max_retries < 0 or concurrency < 1:
            raise ValueError("timeout_s must be > 0, max_retries >= 0 and concurrency >= 1")
        from openai import OpenAI

        self.base_url, self.model = base_url.rstrip("/"), model
        self.timeout_s, self.max_retries, self.concurrency = timeout_s, max_retries, concurrency
        self._client = OpenAI(base_url=self.base_url, api_key=api_key, timeout=timeout_s, max_retries=max_retries)
        self.cache = ResponseCache(Path(cache_dir)) if cache_dir is not None else None
        self.stats = ClientStats()
        self._lock = threading.Lock()

    def chat(self, messages: Sequence[dict[str, str]], *, temperature: float = 0.0, max_tokens: int = 1024,
             seed: int = 0, stop: Sequence[str] | None = None) -> ChatReply:
        """One reply (from the cache when the same request was answered before); LLMError when there is none."""
        params = {"temperature": temperature, "max_tokens": max_tokens, "seed": seed, "stop": list(stop or [])}
        key = cache_key(self.base_url, self.model, messages, params)
        if self.cache is not None:
            hit = self.cache.get(key)
            if hit is not None:
                with self._lock:
                    self.stats.cached += 1
                return hit
        reply = self._call(list(messages), params)
        with self._lock:
            self.stats.calls += 1
            self.stats.prompt_tokens += reply.prompt_tokens
            self.stats.completion_tokens += reply.completion_tokens
        if self.cache is not None:
            self.cache.put(key, reply)
        return reply

    def chat_many(self, requests: Sequence[Sequence[dict[str, str]]], **kwargs: Any) -> list[ChatReply]:
        """`chat` for several message lists, at most `concurrency` at a time, replies in order."""
        if len(requests) <= 1 or self.concurrency == 1:
            return [self.chat(m, **kwargs) for m in requests]
        with ThreadPoolExecutor(max_workers=self.concurrency) as pool:
            return list(pool.map(lambda m: self.chat(m, **kwargs), requests))

    def _call(self, messages: list[dict[str, str]], params: dict[str, Any]) -> ChatReply:
        import openai

        where = f"the LLM endpoint {self.base_url} (model {self.model})"
        try:
            response = self._client.chat.completions.create(
                model=self.model, messages=messages,  # type: ignore[arg-type]
                temperature=params["temperature"], max_tokens=params["max_tokens"], seed=params["seed"],
                stop=params["stop"] or None)
        except openai.APITimeoutError:
            raise LLMError(f"{where} did not answer within {self.timeout_s:g} s ({self.max_retries} retries); a "
                           "stalled or overloaded server: raise --llm-timeout or check the server") from None
        except openai.APIConnectionError as err:
            raise LLMError(f"cannot reach {where}: {err.__cause__ or err}; is the server running "
                           "(e.g. 'tgpo llm serve --port 8000')?") from None
        except openai.APIStatusError as err:
            raise LLMError(f"{where} refused the request: HTTP {err.status_code}: {_server_message(err)}") from None
        except openai.APIError as err:   # e.g. a body that is not a chat completion
            raise LLMError(f"{where} returned something that is not a chat completion: {err}") from None
        choices = getattr(response, "choices", None) or []
        message = getattr(choices[0], "message", None) if choices else None
        text = getattr(message, "content", None)
        if not isinstance(text, str):
            raise LLMError(f"{where} returned a reply without text: {str(response)[:200]}")
        usage = getattr(response, "usage", None)
        return ChatReply(text, int(getattr(usage, "prompt_tokens", 0) or 0),
                         int(getattr(usage, "completion_tokens", 0) or 0),
                         str(getattr(choices[0], "finish_reason", "") or ""))


def _server_message(err: Any) -> str:
    body = getattr(err, "body", None)
    if isinstance(body, dict):
        inner = body.get("error", body)
        if isinstance(inner, dict) and inner.get("message"):
            return str(inner["message"])[:300]
    return str(getattr(err, "message", err))[:300]


__all__ = ["NO_KEY", "ChatClient", "ChatReply", "ClientStats", "LLMError", "ResponseCache", "api_key_from_env",
           "cache_key"]
