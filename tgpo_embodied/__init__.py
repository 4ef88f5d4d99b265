"""tgpo-embodied: household instructions to verified robot plans (see the README).

The project loads models only from installed packages and local folders, so the Hugging Face hub's telemetry
(a background thread that trainers start) is off unless a user turns it on.
"""

import os

os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
