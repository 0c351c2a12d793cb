"""xrlab.config: the checkout root and the real recordings folder (the one definition of each)."""

from xrlab import config


def test_checkout_root_is_the_folder_with_xrlabs_pyproject():
    root = config.checkout_root()
    assert root is not None and (root / "pyproject.toml").is_file() and (root / "xrlab" / "config.py").is_file()


def test_real_data_dir_follows_the_variable_and_says_none_when_absent(monkeypatch, tmp_path):
    monkeypatch.setenv(config.REAL_DATA_ENV, str(tmp_path))
    assert config.real_data_dir() == tmp_path
    monkeypatch.setenv(config.REAL_DATA_ENV, str(tmp_path / "missing"))
    assert config.real_data_dir() is None


def test_real_data_dir_defaults_to_shared_beside_the_checkout(monkeypatch):
    monkeypatch.delenv(config.REAL_DATA_ENV, raising=False)
    beside = config.checkout_root().parent / "shared" / "data" / "real"
    assert config.real_data_dir() == (beside if beside.is_dir() else None)
