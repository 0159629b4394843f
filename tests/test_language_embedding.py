"""The MiniLM encoder on ONNX Runtime: equal to the torch one, its export, and its failure paths.

The torch encoder (`encoder_export.torch_embed`) is the one the task recognizer was trained on;
the ONNX export must give the same vectors (within 1e-5 per component), the same token ids, and
a recognition must never import torch. The export-on-first-use test really exports (about 5 s
once torch is loaded) into a temporary cache; the damaged-file tests copy that export.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ites_agent.config import PROJECT_ROOT
from ites_agent.errors import ModelFileError
from ites_agent.language import embedding
from ites_agent.language.embedding import (
    ENCODER_FILE,
    MARKER,
    Embedder,
    ensure_encoder,
    get_embedder,
    model_dir,
    verified_marker,
)

pytest.importorskip("torch")
pytest.importorskip("onnx")

SENTENCES = [
    "grasp the cup",
    "Okay, now I slowly pour the water into the big glass.",
    "please the spam",  # a misheard "place"
    "",  # blank: embedded as "."
    "Café au lait, naïve résumé, 日本語 🙂",
    "Hold on, is it recording?",
    " ".join(["then I wipe the long wooden table"] * 30),  # over 128 tokens: cut
]


class Lines(logging.Handler):
    """Collects the log lines of one call."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


@pytest.fixture(scope="module")
def first_use(tmp_path_factory) -> tuple[Path, list[str]]:
    """A real export into an empty temporary cache, through the first-use path, and its log."""
    cache = tmp_path_factory.mktemp("cache")
    handler = Lines()
    logger = logging.getLogger(embedding.__name__)
    logger.addHandler(handler)
    try:
        path = ensure_encoder(cache_dir=cache)
    finally:
        logger.removeHandler(handler)
    return path, handler.lines


@pytest.fixture(scope="module")
def exported(first_use) -> Path:
    return first_use[0]


def copy_export(exported: Path, dest: Path) -> Path:
    """A private copy of the export folder (file and marker) to damage; returns its file."""
    folder = dest / "minilm"
    shutil.copytree(exported.parent, folder)
    return folder / ENCODER_FILE


def test_onnx_embeddings_equal_the_torch_ones():
    from ites_agent.language.encoder_export import torch_embed

    new = get_embedder().embed(SENTENCES)
    old = torch_embed(SENTENCES)
    assert new.shape == (len(SENTENCES), 384) and new.dtype == np.float32
    assert np.abs(new - old).max() < 1e-5
    assert np.allclose(np.linalg.norm(new, axis=1), 1.0, atol=1e-5)
    assert (new[0] @ new[1]) < 0.9  # different sentences stay apart


def test_token_ids_equal_the_transformers_tokenizer():
    from ites_agent.language.encoder_export import torch_encoder, torch_inputs

    tokenizer = embedding.load_tokenizer(model_dir())
    ids, mask = embedding.model_inputs(tokenizer, SENTENCES)
    reference = torch_inputs(torch_encoder(model_dir())[0], SENTENCES)
    assert ids.shape[1] == embedding.MAX_TOKENS  # the long sentence was cut, the rest padded
    np.testing.assert_array_equal(ids, reference["input_ids"].numpy())
    np.testing.assert_array_equal(mask, reference["attention_mask"].numpy())


def test_batching_and_order_do_not_change_an_embedding():
    embedder = get_embedder()
    together = embedder.embed(SENTENCES)
    alone = np.vstack([embedder.embed([s]) for s in SENTENCES])
    assert np.abs(together - alone).max() < 1e-6
    assert embedder.embed([]).shape == (0, 384)


def test_missing_export_is_made_on_first_use_with_one_log_line(first_use, caplog):
    exported, lines = first_use
    assert len(lines) == 1 and str(exported) in lines[0] and "exporting" in lines[0]
    record = verified_marker(exported.parent, model_dir(), deep=True)
    assert record is not None and record["size"] == exported.stat().st_size
    with caplog.at_level(logging.WARNING):
        assert ensure_encoder(cache_dir=exported.parent.parent.parent) == exported
    assert caplog.records == []  # already there: no second export, no log
    again = Embedder(encoder_file=exported).embed(SENTENCES[:3])
    assert np.abs(again - get_embedder().embed(SENTENCES[:3])).max() < 1e-6


def test_stale_or_truncated_export_is_not_trusted(exported, tmp_path):
    path = copy_export(exported, tmp_path)
    assert verified_marker(path.parent, model_dir()) is not None
    marker = json.loads((path.parent / MARKER).read_text())
    marker["source"]["format"] = embedding.EXPORT_FORMAT + 1  # an older export's graph
    (path.parent / MARKER).write_text(json.dumps(marker))
    assert verified_marker(path.parent, model_dir()) is None
    shutil.copy(exported.parent / MARKER, path.parent / MARKER)
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size // 2)
    assert verified_marker(path.parent, model_dir()) is None


def test_garbage_of_the_right_size_names_the_file_and_the_fix(exported, tmp_path):
    path = copy_export(exported, tmp_path)
    path.write_bytes(b"\0" * path.stat().st_size)
    assert verified_marker(path.parent, model_dir()) is not None  # sizes alone cannot tell
    assert verified_marker(path.parent, model_dir(), deep=True) is None  # the set-up's check can
    with pytest.raises(ModelFileError) as err:
        Embedder(encoder_file=path)
    message = str(err.value)
    assert str(path) in message and "setup_assets" in message and "\n" not in message


def test_altered_weights_fail_the_probe_check(exported, tmp_path):
    from safetensors.numpy import load_file

    path = copy_export(exported, tmp_path)
    gamma = load_file(str(model_dir() / "model.safetensors"))[
        "encoder.layer.0.attention.output.LayerNorm.weight"
    ]
    data = bytearray(path.read_bytes())
    at = data.find(gamma.tobytes())
    assert at >= 0, "the layer-0 LayerNorm weights are stored verbatim in the export"
    data[at : at + gamma.nbytes] = (gamma * 1.5).astype(np.float32).tobytes()
    path.write_bytes(bytes(data))  # same size, still a valid graph: only the probe can tell
    with pytest.raises(ModelFileError, match="differ from torch's") as err:
        Embedder(encoder_file=path)
    assert str(path) in str(err.value)


def test_missing_marker_names_it(exported, tmp_path):
    path = copy_export(exported, tmp_path)
    (path.parent / MARKER).unlink()
    with pytest.raises(ModelFileError) as err:
        Embedder(encoder_file=path)
    assert MARKER in str(err.value) and "setup_assets" in str(err.value)


def test_cli_reports_a_corrupt_export_in_one_line(exported, tmp_path):
    folder = tmp_path / "models" / embedding.ENCODER_DIRNAME
    folder.parent.mkdir(parents=True)
    copy_export(exported, tmp_path).parent.rename(folder)
    (folder / ENCODER_FILE).write_bytes(b"\0" * exported.stat().st_size)
    env = {**os.environ, "ITES_PATHS__CACHE_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-m", "ites_agent.cli", "recognize", "grasp it"],
                          capture_output=True, text=True, env=env, cwd=PROJECT_ROOT, timeout=60)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(folder / ENCODER_FILE) in lines[0], proc.stderr


def test_a_recognition_imports_neither_torch_nor_transformers():
    code = (
        "import json, sys\n"
        "from ites_agent.language.tasks import TaskRecognizer\n"
        "from ites_agent.language.sequence import recognize_sequence\n"
        "r = TaskRecognizer.load()\n"
        "rec = r.recognize('pick up the red cup')\n"
        "seq = recognize_sequence(['grasp it', 'place it on the tray'], r)\n"
        "print(json.dumps({'task': rec.task, 'object': rec.object,\n"
        "    'steps': [s.task for s in seq.steps],\n"
        "    'loaded': sorted(m for m in ('torch', 'transformers') if m in sys.modules)}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=PROJECT_ROOT, timeout=120, check=True)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["task"] == "PTG11" and result["object"] == "cup"
    assert result["steps"] == ["GRASP", "PTG13"]
    assert result["loaded"] == []  # "torch" absent: not loaded, and not left blocked (None)
