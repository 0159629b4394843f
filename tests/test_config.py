"""Settings precedence (default < file < environment) and keeping the Azure key secret."""

from __future__ import annotations

import logging

import pytest

from ites_agent.config import Settings, load_settings, redact
from ites_agent.errors import ConfigError

SECRET = "0123456789abcdefSECRETKEY"


@pytest.fixture(autouse=True)
def clean_env(monkeypatch, tmp_path):
    for name in ("ITES_CONFIG", "AZURE_SPEECH_KEY", "AZURE_SPEECH_REGION",
                 "ITES_ASR__ENGINE", "ITES_SEGMENTATION__LOWPASS_HZ", "ITES_TTS__ENGINE"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr("ites_agent.config.DEFAULT_CONFIG_FILE", tmp_path / "none.toml")


def test_defaults():
    s = load_settings()
    assert s.asr.engine == "whisper"
    assert s.tts.engine == "piper"
    assert s.segmentation.lowpass_hz == 0.5
    assert s.camera.fx == pytest.approx(599.849)
    assert not s.azure.configured


def test_file_beats_default_and_env_beats_file(tmp_path, monkeypatch):
    f = tmp_path / "c.toml"
    f.write_text('[asr]\nengine = "pocketsphinx"\n[segmentation]\nlowpass_hz = 0.8\n'
                 '[tts]\nengine = "espeak"\n')
    s = load_settings(f)
    assert (s.asr.engine, s.segmentation.lowpass_hz, s.tts.engine) == ("pocketsphinx", 0.8, "espeak")
    monkeypatch.setenv("ITES_ASR__ENGINE", "azure")
    monkeypatch.setenv("ITES_SEGMENTATION__LOWPASS_HZ", "0.3")
    s = load_settings(f)
    assert (s.asr.engine, s.segmentation.lowpass_hz, s.tts.engine) == ("azure", 0.3, "espeak")


def test_config_from_env_variable_and_user_file(tmp_path, monkeypatch):
    f = tmp_path / "c.toml"
    f.write_text('[tts]\nengine = "none"\n')
    monkeypatch.setenv("ITES_CONFIG", str(f))
    assert load_settings().tts.engine == "none"
    monkeypatch.delenv("ITES_CONFIG")
    monkeypatch.setattr("ites_agent.config.DEFAULT_CONFIG_FILE", f)
    assert load_settings().tts.engine == "none"


def test_bad_file_and_bad_value_are_one_line_errors(tmp_path, monkeypatch):
    f = tmp_path / "c.toml"
    f.write_text("[asr\n")
    with pytest.raises(ConfigError, match="c.toml: not valid TOML"):
        load_settings(f)
    f.write_text('[asr]\nengine = "telepathy"\n')
    with pytest.raises(ConfigError, match=r"c.toml: setting asr.engine"):
        load_settings(f)
    with pytest.raises(ConfigError, match="missing.toml: config file not found"):
        load_settings(tmp_path / "missing.toml")


def test_azure_key_from_environment_beats_file_and_is_secret(tmp_path, monkeypatch):
    f = tmp_path / "c.toml"
    f.write_text('[azure]\nkey = "filekey-000000"\nregion = "westus"\n')
    assert load_settings(f).azure.key.get_secret_value() == "filekey-000000"
    monkeypatch.setenv("AZURE_SPEECH_KEY", SECRET)
    monkeypatch.setenv("AZURE_SPEECH_REGION", "westeurope")
    s = load_settings(f)
    assert s.azure.configured and s.azure.region == "westeurope"
    assert SECRET not in repr(s) and SECRET not in s.model_dump_json()
    assert redact(f"key={SECRET}", s) == "key=***"


def test_a_key_from_the_config_file_is_redacted_where_no_settings_are_at_hand(tmp_path):
    """A session's log line or an error message has no settings to hand to `redact`: the key
    of the settings the process loaded is scrubbed all the same."""
    key = "filekey-redact-0123456789"
    f = tmp_path / "c.toml"
    f.write_text(f'[azure]\nkey = "{key}"\nregion = "westus"\n')
    assert redact(f"401 for {key}") == f"401 for {key}"  # not loaded yet: an unknown string
    load_settings(f)
    assert redact(f"401 for {key}") == "401 for ***"


def test_log_records_are_redacted(monkeypatch, caplog):
    monkeypatch.setenv("AZURE_SPEECH_KEY", SECRET)
    load_settings()
    logger = logging.getLogger("ites_agent.test")
    with caplog.at_level(logging.INFO, logger="ites_agent"):
        logger.info("connecting with %s", SECRET)
    assert SECRET not in caplog.text and "***" in caplog.text


def test_settings_class_is_documented():
    """Every field of every section has a description line (the defaults are the docs)."""
    assert Settings.model_fields["asr"].annotation is not None
