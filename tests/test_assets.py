import pytest

from dexnoma.errors import AssetError, ConfigError
from dexnoma.hand.model import load_hand
from dexnoma.hand.spec import get_hand_spec


def test_missing_menagerie_root_names_the_fix(monkeypatch, tmp_path):
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path / "nowhere"))
    with pytest.raises(AssetError, match="set MENAGERIE_ROOT"):
        load_hand("allegro")


def test_no_root_and_no_network_names_the_fix(monkeypatch, tmp_path):
    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    monkeypatch.setenv("MENAGERIE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MENAGERIE_BASE_URL", (tmp_path / "no-server").as_uri())
    with pytest.raises(AssetError) as info:
        load_hand("allegro")
    message = str(info.value)
    assert "MENAGERIE_ROOT" in message and "\n" not in message


def test_unknown_hand_lists_valid_names():
    with pytest.raises(ConfigError, match="allegro, leap, shadow"):
        get_hand_spec("robotiq")
