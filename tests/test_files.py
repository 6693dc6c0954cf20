"""assistive_marl.files: a file is written whole or not at all."""

import json
import os
import stat

import pytest

from assistive_marl.files import PARTIAL_SUFFIX, atomic_path, write_atomic, write_json_atomic


def test_a_failed_write_leaves_the_old_file_and_no_partial(tmp_path):
    target = tmp_path / "run" / "result.json"
    write_json_atomic(str(target), {"a": 1})  # makes the directory
    with pytest.raises(RuntimeError, match="killed"):
        with atomic_path(str(target)) as partial:
            assert partial.endswith(PARTIAL_SUFFIX) and os.path.dirname(partial) == str(target.parent)
            with open(partial, "w", encoding="utf-8") as handle:
                handle.write('{"a": ')  # half a file
            raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"a": 1}
    assert os.listdir(target.parent) == ["result.json"]


def test_a_write_gives_the_bytes_and_the_usual_mode(tmp_path):
    target = tmp_path / "blob.bin"
    write_atomic(str(target), b"\x00\x01", fsync=True)
    write_atomic(str(tmp_path / "text.txt"), "é\n")
    assert target.read_bytes() == b"\x00\x01" and (tmp_path / "text.txt").read_bytes() == "é\n".encode()
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o666 & ~umask  # not mkstemp's 0600
    write_json_atomic(str(tmp_path / "c.json"), {"b": 2, "a": 1}, indent=None, sort_keys=True)
    assert (tmp_path / "c.json").read_text() == '{"a": 1, "b": 2}'
