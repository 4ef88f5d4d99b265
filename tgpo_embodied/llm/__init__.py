"""Large language models over the OpenAI-compatible chat-completions API: the project's one client and a local
server.

- `client`: `ChatClient`, the only way the project calls an LLM (time-outs, retries with back-off on 429 and
  5xx, a concurrency limit, a response cache on disk, clear errors); used by the `openai:MODEL` policy and the
  LLM trace corrector of TGPO;
- `server`: `tgpo llm serve`, an OpenAI-compatible HTTP server over a local transformers model (a checkpoint
  of this project or SmolLM2-135M-Instruct from its package), for people without a server and for the tests.

Nothing here imports torch at import time.
"""
