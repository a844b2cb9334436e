import pms


def test_version_matches_core():
    assert pms.__version__ == pms._core.__version__
