"""`spd data` reaches spd-data through its front door: preview-augment, export and edit."""

from pathlib import Path

import pytest

from spd_apps import cli, cmd_data


def test_export_and_edit_are_spd_datas_exported_commands(capsys):
    import spd_data

    with pytest.raises(SystemExit) as e:
        cli.main(["data", "export", "--help"])
    assert e.value.code == 0
    assert "--backend" in capsys.readouterr().out  # spd_data.export_command's own parser
    with pytest.raises(SystemExit):
        cli.main(["data", "edit", "--help"])
    assert "delete" in capsys.readouterr().out
    assert "spd_data._" not in Path(cmd_data.__file__).read_text()  # no private module named in a string
    assert {"export_command", "edit_command", "preview_augmentations"} <= set(spd_data.__all__)


def test_preview_augment_names_a_folder_that_is_not_a_dataset(capsys, tmp_path):
    pytest.importorskip("torch")
    assert cli.main(["data", "preview-augment", str(tmp_path)]) == 2
    assert "index.json" in capsys.readouterr().err
