"""`tgpo llm serve`: an OpenAI-compatible chat-completions server over a local transformers model.

For people without an LLM server, and for the tests, which start it on a free loopback port and talk to it through
the project's real client. It serves one model (a checkpoint directory of this project, or `smollm2-135m`,
SmolLM2-135M-Instruct from its installed package) on the standard library's threading HTTP server:

- `GET /v1/models`: the one model;
- `POST /v1/chat/completions`: `messages`, `temperature` (0: greedy), `max_tokens`, `seed`, `stop`; the reply in
  the chat-completion layout with token usage. Requests are answered one at a time (one model in memory).

Errors come back as HTTP status codes with an OpenAI-style `{"error": {"message": ...}}` body: 400 for a malformed
request (not JSON, no messages, a bad field), 404 for another model or path, 503 while the backend is overloaded,
500 when generation fails. Streaming, tools and `n > 1` are not served (400 says so).
"""

from __future__ import annotations

import json
import threading
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, Protocol


class Overloaded(RuntimeError):
    """The backend cannot take a request now (answered 503, which clients retry)."""


@dataclass(frozen=True)
class Generated:
    """What a backend wrote for one request."""

    text: str
    prompt_tokens: int
    completion_tokens: int
    finish_reason: str   # "stop" or "length"


class ChatBackend(Protocol):
    """A model behind the server."""

    name: str

    def complete(self, messages: Sequence[dict[str, str]], *, temperature: float, max_tokens: int, seed: int,
                 stop: Sequence[str]) -> Generated:
        ...


class TransformersBackend:
    """A causal LM with a chat template (`policy.models.load_model`: a checkpoint directory or `smollm2-135m`)."""

    def __init__(self, spec: str | Path, *, name: str | None = None) -> None:
        from tgpo_embodied.policy.models import load_model

        checkpoint = load_model(spec)
        self.model, self.tokenizer = checkpoint.model, checkpoint.tokenizer
        if not getattr(self.tokenizer, "chat_template", None):
            raise ValueError(f"{spec}: its tokenizer has no chat template, so chat messages cannot be rendered")
        self.model.eval()
        self.name = name or Path(str(spec)).name

    def complete(self, messages: Sequence[dict[str, str]], *, temperature: float, max_tokens: int, seed: int,
                 stop: Sequence[str]) -> Generated:
        import torch

        from tgpo_embodied.policy.generation import stop_token_ids

        ids = self.tokenizer.apply_chat_template(list(messages), add_generation_prompt=True, return_tensors="pt",
                                                 return_dict=True)["input_ids"]
        options: dict[str, Any] = {"max_new_tokens": max_tokens, "eos_token_id": stop_token_ids(self.tokenizer),
                                   "pad_token_id": self.tokenizer.pad_token_id or self.tokenizer.eos_token_id}
        if temperature > 0:
            options.update(do_sample=True, temperature=temperature, top_p=1.0, top_k=0)
            torch.manual_seed(seed)   # the server answers one request at a time: the global generator is ours
        else:
            options.update(do_sample=False, temperature=None, top_p=None, top_k=None)
        with torch.no_grad():
            out = self.model.generate(input_ids=ids, attention_mask=torch.ones_like(ids), **options)
        new = out[0, ids.shape[1]:].tolist()
        text = self.tokenizer.decode(new, skip_special_tokens=True)
        finish = "stop" if new and new[-1] in options["eos_token_id"] else "length"
        for marker in stop:
            cut = text.find(marker) if marker else -1
            if cut >= 0:
                text, finish = text[:cut], "stop"
        return Generated(text, int(ids.shape[1]), len(new), finish)


class RequestError(ValueError):
    """A request the server answers with an HTTP error status."""

    def __init__(self, status: int, message: str, kind: str = "invalid_request_error") -> None:
        super().__init__(message)
        self.status, self.kind = status, kind


def parse_chat_request(body: bytes, served: str) -> dict[str, Any]:
    """The checked fields of a chat-completions body; RequestError (400/404) naming what is wrong."""
    try:
        data = json.loads(body or b"")
    except ValueError as err:
        raise RequestError(400, f"the body is not JSON: {err}") from None
    if not isinstance(data, dict):
        raise RequestError(400, "the body must be a JSON object")
    model = data.get("model")
    if not isinstance(model, str) or not model:
        raise RequestError(400, "'model' is required (a string)")
    if model != served:
        raise RequestError(404, f"model {model!r} is not served here (this server serves {served!r})",
                           "model_not_found")
    messages = data.get("messages")
    if not isinstance(messages, list) or not messages:
        raise RequestError(400, "'messages' must be a non-empty list")
    for i, m in enumerate(messages):
        if not (isinstance(m, dict) and m.get("role") in ("system", "user", "assistant")
                and isinstance(m.get("content"), str)):
            raise RequestError(400, f"messages[{i}] must be {{'role': system|user|assistant, 'content': text}}")
    if data.get("stream"):
        raise RequestError(400, "streaming is not served by tgpo llm serve")
    if data.get("n", 1) != 1:
        raise RequestError(400, "only n = 1 is served")
    temperature = data.get("temperature", 1.0)
    max_tokens = data.get("max_tokens", data.get("max_completion_tokens", 512))
    seed = data.get("seed", 0)
    stop = data.get("stop") or []
    stop = [stop] if isinstance(stop, str) else stop
    if isinstance(temperature, bool) or not isinstance(temperature, (int, float)) or not 0 <= temperature <= 5:
        raise RequestError(400, "'temperature' must be a number in [0, 5]")
    if isinstance(max_tokens, bool) or not isinstance(max_tokens, int) or not 1 <= max_tokens <= 8192:
        raise RequestError(400, "'max_tokens' must be an integer in [1, 8192]")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise RequestError(400, "'seed' must be an integer")
    if not isinstance(stop, list) or not all(isinstance(s, str) for s in stop):
        raise RequestError(400, "'stop' must be a string or a list of strings")
    return {"messages": [{"role": m["role"], "content": m["content"]} for m in messages],
            "temperature": float(temperature), "max_tokens": max_tokens, "seed": seed, "stop": stop}


def completion_body(model: str, out: Generated) -> dict[str, Any]:
    """A chat-completion object as the OpenAI API writes it."""
    return {"id": f"chatcmpl-{uuid.uuid4().hex[:24]}", "object": "chat.completion", "created": int(time.time()),
            "model": model,
            "choices": [{"index": 0, "message": {"role": "assistant", "content": out.text},
                         "finish_reason": out.finish_reason}],
            "usage": {"prompt_tokens": out.prompt_tokens, "completion_tokens": out.completion_tokens,
                      "total_tokens": out.prompt_tokens + out.completion_tokens}}


class ChatServer(ThreadingHTTPServer):
    """The HTTP server; `serve_forever()` to run, `shutdown()` from another thread to stop."""

    daemon_threads = True

    def __init__(self, backend: ChatBackend, host: str = "127.0.0.1", port: int = 8000, *,
                 quiet: bool = True) -> None:
        super().__init__((host, port), _Handler)
        self.backend, self.quiet = backend, quiet
        self.lock = threading.Lock()
        self.served = 0

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/v1"


class _Handler(BaseHTTPRequestHandler):
    server: ChatServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:
        if not self.server.quiet:
            super().log_message(format, *args)

    def _send(self, status: int, body: dict[str, Any]) -> None:
        data = json.dumps(body).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def _error(self, status: int, message: str, kind: str) -> None:
        self._send(status, {"error": {"message": message, "type": kind, "code": status}})

    def do_GET(self) -> None:
        if self.path.rstrip("/") in ("/v1/models", "/models"):
            self._send(200, {"object": "list", "data": [{"id": self.server.backend.name, "object": "model",
                                                         "owned_by": "tgpo-embodied"}]})
        else:
            self._error(404, f"no such path {self.path} (served: GET /v1/models, POST /v1/chat/completions)",
                        "not_found")

    def do_POST(self) -> None:
        length = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(length) if length else b""
        if self.path.rstrip("/") not in ("/v1/chat/completions", "/chat/completions"):
            self._error(404, f"no such path {self.path} (served: POST /v1/chat/completions)", "not_found")
            return
        backend = self.server.backend
        try:
            request = parse_chat_request(body, backend.name)
            with self.server.lock:
                out = backend.complete(request["messages"], temperature=request["temperature"],
                                       max_tokens=request["max_tokens"], seed=request["seed"],
                                       stop=request["stop"])
                self.server.served += 1
        except RequestError as err:
            self._error(err.status, str(err), err.kind)
            return
        except Overloaded as err:
            self._error(503, f"overloaded: {err}", "server_error")
            return
        except Exception as err:   # a generation failure is the client's 500, not a dead server
            self._error(500, f"generation failed: {type(err).__name__}: {err}", "server_error")
            return
        self._send(200, completion_body(backend.name, out))


def start_in_thread(backend: ChatBackend, host: str = "127.0.0.1", port: int = 0) -> ChatServer:
    """A running server (port 0: a free one) on a background thread; `shutdown()` and `server_close()` stop it."""
    server = ChatServer(backend, host, port)
    threading.Thread(target=server.serve_forever, name="tgpo-llm-serve", daemon=True).start()
    return server


__all__ = ["ChatBackend", "ChatServer", "Generated", "Overloaded", "RequestError", "TransformersBackend",
           "completion_body", "parse_chat_request", "start_in_thread"]
