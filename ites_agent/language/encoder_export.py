"""MiniLM exported to ONNX at set-up, and the torch encoder the export must match.

Why a module of its own: it is the only language code that imports torch and transformers
(3.7 s), and it runs once per install (`setup_assets.py`) or when the cache was wiped, never on
the way to a recognition. The torch encoder here is the one the task recognizer was trained with
(Hugging Face tokenizer, BERT, attention-masked mean pooling, L2 norm); the export puts exactly
that module, pooling included, into the ONNX graph, and is accepted only when ONNX Runtime
reproduces torch's embeddings of the probe sentences (`embedding.PROBE_TOLERANCE`). torch's
legacy TorchScript exporter (`dynamo=False`) needs the `onnx` package to write the file.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from ites_agent.cache_folders import publish_folder
from ites_agent.digests import file_sha256
from ites_agent.errors import ModelFileError
from ites_agent.language.encoder_files import (
    ENCODER_FILE,
    MARKER,
    MAX_TOKENS,
    PROBE_TEXTS,
    REPAIR,
    model_dir,
    source_stamp,
    verified_marker,
)

log = logging.getLogger(__name__)

OPSET = 17
"""ONNX opset of the export (onnxruntime 1.32 runs up to 23; 17 has LayerNormalization)."""
EXPORT_NEEDS = ("torch", "transformers", "onnx")
"""What exporting takes (the `onnx` package writes the file for torch's exporter)."""


@functools.cache
def torch_encoder(source: Path):
    """(Hugging Face tokenizer, torch sentence encoder) of the MiniLM folder, loaded once."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    import torch  # deferred here and below: torch + transformers take 3.7 s to import
    from transformers import AutoModel, AutoTokenizer
    from transformers.utils import logging as hf_logging

    hf_logging.set_verbosity_error()
    hf_logging.disable_progress_bar()

    class SentenceEncoder(torch.nn.Module):
        """BERT, then attention-masked mean pooling and L2 norm: ids and mask in, 384-d out."""

        def __init__(self, bert: torch.nn.Module) -> None:
            super().__init__()
            self.bert = bert

        def forward(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
            hidden = self.bert(
                input_ids=input_ids,
                attention_mask=attention_mask,
                token_type_ids=torch.zeros_like(input_ids),
            ).last_hidden_state
            mask = attention_mask.unsqueeze(-1).to(hidden.dtype)
            pooled = (hidden * mask).sum(dim=1) / mask.sum(dim=1).clamp(min=1e-9)
            return torch.nn.functional.normalize(pooled, p=2, dim=1)

    tokenizer = AutoTokenizer.from_pretrained(str(source))
    module = SentenceEncoder(AutoModel.from_pretrained(str(source), attn_implementation="eager"))
    module.eval()
    return tokenizer, module


def torch_inputs(tokenizer, texts: Sequence[str]) -> dict:
    """Tensors of one batch, cut at 128 tokens and padded to the longest (blank -> ".")."""
    batch = [t if t.strip() else "." for t in texts]
    return tokenizer(batch, padding=True, truncation=True, max_length=MAX_TOKENS,
                     return_tensors="pt")


def torch_embed(
    texts: Sequence[str], source: Path | None = None, batch_size: int = 64
) -> np.ndarray:
    """The reference embeddings: MiniLM on torch, as the task recognizer was trained on them."""
    import torch  # deferred: torch takes seconds to import

    tokenizer, module = torch_encoder(source or model_dir())
    texts = list(texts)
    out = [np.zeros((0, 384), dtype=np.float32)]
    with torch.inference_mode():
        for start in range(0, len(texts), batch_size):
            enc = torch_inputs(tokenizer, texts[start : start + batch_size])
            out.append(module(enc["input_ids"], enc["attention_mask"]).numpy().astype(np.float32))
    return np.concatenate(out, axis=0)


def export_onnx(
    folder: Path, source: Path | None = None, verify: Callable[[Path], object] | None = None
) -> Path:
    """Export the torch encoder to `folder/model.onnx` and verify it; returns the file.

    `verify(file)` raises unless the run-time encoder loads the new export and matches torch on
    the probe sentences (`embedding.ensure_encoder` passes ONNX Runtime's `Embedder`).

    Atomic like the whisper weights: written and checked in a temporary sibling folder, then
    renamed into place, so a crash never leaves a half-written export that a later start loads.
    """
    source = source or model_dir()
    folder = Path(folder)
    missing = [name for name in EXPORT_NEEDS if find_spec(name) is None]
    if missing:
        raise ModelFileError(
            f"{folder / ENCODER_FILE}: cannot export MiniLM to ONNX here, {', '.join(missing)} "
            f"not installed; install the project's dependencies, then {REPAIR}"
        )
    import torch  # deferred: torch takes seconds to import

    started = time.perf_counter()
    tokenizer, module = torch_encoder(source)
    example = torch_inputs(tokenizer, PROBE_TEXTS)  # one row padded: the mask stays in the graph
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    except OSError as exc:
        raise ModelFileError(f"{folder}: cannot write the ONNX export here ({exc})") from None
    try:
        target = tmp / ENCODER_FILE
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # tracer notes about constant shapes, not ours
            torch.onnx.export(
                module,
                (example["input_ids"], example["attention_mask"]),
                str(target),
                input_names=["input_ids", "attention_mask"],
                output_names=["sentence_embedding"],
                dynamic_axes={
                    "input_ids": {0: "batch", 1: "tokens"},
                    "attention_mask": {0: "batch", 1: "tokens"},
                    "sentence_embedding": {0: "batch"},
                },
                opset_version=OPSET,
                dynamo=False,
            )
        probe = torch_embed(PROBE_TEXTS, source)
        record = {
            "source": source_stamp(source),
            "size": target.stat().st_size,
            "sha256": file_sha256(target),
            "probe": [[round(float(x), 8) for x in row] for row in probe],
            "exported_with": f"torch {torch.__version__}, opset {OPSET}",
        }
        (tmp / MARKER).write_text(json.dumps(record), encoding="utf-8")
        if verify is not None:
            verify(target)  # raises unless ONNX Runtime matches torch
        publish_folder(tmp, folder, lambda d: verified_marker(d, source, deep=True))
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    log.info("exported %s in %.1f s", folder / ENCODER_FILE, time.perf_counter() - started)
    return folder / ENCODER_FILE
