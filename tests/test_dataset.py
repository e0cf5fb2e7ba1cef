"""Manifests: reading, validation errors naming the file and line, canonical writing."""

from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd
import pytest

from facegeo.data.manifest import (KNOWN_COLUMNS, REQUIRED_COLUMNS, check_subjects, read_manifest,
                                   read_truth, scan_options,
                             write_manifest, write_truth)
from facegeo.core.errors import ManifestError


@pytest.fixture
def dataset(tmp_path):
    """A data-set folder with three (empty) scan files."""
    root = tmp_path / "data"
    (root / "scans").mkdir(parents=True)
    for sid in ("s1_neutral", "s1_smile", "s2_neutral"):
        (root / "scans" / f"{sid}.ply").write_bytes(b"ply\n")
    return root


def _write(path, text):
    path.write_text(text)
    return path


GOOD = ("scan_id,subject,expression,path\n"
        "s1_neutral,s1,neutral,scans/s1_neutral.ply\n"
        "s1_smile,s1,smile,scans/s1_smile.ply\n"
        "s2_neutral,s2,neutral,./scans/../scans/s2_neutral.ply\n")


def test_good_manifest(dataset):
    df = read_manifest(_write(dataset / "manifest.csv", GOOD))
    assert list(df.columns) == list(REQUIRED_COLUMNS)
    assert df["scan_id"].tolist() == ["s1_neutral", "s1_smile", "s2_neutral"]
    assert df["subject"].tolist() == ["s1", "s1", "s2"]
    root = dataset.resolve()
    assert df["path"].tolist() == [str(root / "scans" / f"{s}.ply") for s in df["scan_id"]]
    assert all(os.path.isabs(p) for p in df["path"])
    assert df.attrs["root"] == str(root)


def test_tsv_and_sniffing_and_optional_columns(dataset):
    tsv = ("scan_id\tsubject\texpression\tpath\tsession\tunits\tnose_x\tnose_y\tnose_z"
           "\tyaw\tmouth\n"
           "s1_neutral\ts1\tneutral\tscans/s1_neutral.ply\tA\tcm\t1.5\t-2\t30\t-22.5\topen\n"
           "s1_smile\ts1\tsmile\tscans/s1_smile.ply\t\t\t\t\t\t\t\n")
    for name in ("m.tsv", "m.txt"):  # by extension, then sniffed
        df = read_manifest(_write(dataset / name, tsv))
        assert list(df.columns) == list(KNOWN_COLUMNS)
        assert df["session"].tolist() == ["A", ""]
        assert df["units"].tolist() == ["cm", ""]
        np.testing.assert_array_equal(df.loc[0, ["nose_x", "nose_y", "nose_z"]].to_numpy(float),
                                      [1.5, -2.0, 30.0])
        assert df.loc[1, ["nose_x", "nose_y", "nose_z"]].isna().all()
        assert df["nose_x"].dtype == np.float64
        assert df["yaw"].dtype == np.float64 and df.loc[0, "yaw"] == -22.5
        assert np.isnan(df.loc[1, "yaw"])
        assert df["mouth"].tolist() == ["open", ""]


@pytest.mark.parametrize("column, value, problem", [
    ("yaw", "left", "yaw 'left' is not a number of degrees"),
    ("yaw", "200", r"yaw '200' is not within \[-180, 180\] degrees"),
    ("yaw", "nan", "yaw 'nan' is not within"),
    ("mouth", "ajar", "mouth 'ajar' is not one of open, closed"),
])
def test_bad_yaw_and_mouth(dataset, column, value, problem):
    text = f"scan_id,subject,expression,path,{column}\na,s1,smile,scans/s1_smile.ply,{value}\n"
    with pytest.raises(ManifestError, match=rf"m\.csv: line 2 \(scan_id 'a'\): {problem}"):
        read_manifest(_write(dataset / "m.csv", text))


def test_absolute_path_inside_folder_accepted(dataset):
    p = (dataset / "scans" / "s1_smile.ply").resolve()
    df = read_manifest(_write(dataset / "m.csv",
                              f"scan_id,subject,expression,path\nx,s1,smile,{p}\n"))
    assert df["path"].tolist() == [str(p)]


@pytest.mark.parametrize("text, pattern", [
    (GOOD + "s1_smile,s1,smile,scans/s1_smile.ply\n",
     r"m\.csv: line 5 \(scan_id 's1_smile'\): duplicate scan_id, first used on line 3"),
    (GOOD.replace("scans/s1_smile.ply", "scans/missing.ply"),
     r"m\.csv: line 3 \(scan_id 's1_smile'\): scan file 'scans/missing.ply' does not exist"),
    (GOOD.replace("scans/s1_smile.ply", "../outside.ply"),
     r"m\.csv: line 3 \(scan_id 's1_smile'\): path '\.\./outside\.ply' leaves the data-set"),
    (GOOD.replace("scans/s1_smile.ply", "/etc/hosts.ply"),
     r"line 3 .*leaves the data-set folder"),
    (GOOD.replace("path\n", "path,quality\n", 1),
     r"m\.csv: line 1 \(header\): unknown columns \['quality'\]; known columns are "
     r"scan_id, subject, expression, path, session, units, nose_x, nose_y, nose_z"),
    (GOOD.replace("path\n", "path,units\n", 1).replace(".ply\n", ".ply,inch\n", 1),
     r"m\.csv: line 2 \(scan_id '.*'\): units 'inch' is not one of mm, cm, m, auto"),
    (GOOD.replace("s1_smile,", "s1 smile,", 1),
     r"m\.csv: line 3: scan id 's1 smile' is not allowed"),
    (GOOD.replace("s1_smile,", "../s1,", 1), r"line 3: scan id '\.\./s1' is not allowed"),
    (GOOD.replace("s1_smile,", "{s1},", 1), r"line 3: scan id '\{s1\}' is not allowed"),
    (GOOD.replace("s1_smile,", ",", 1), r"m\.csv: line 3: empty scan_id"),
    (GOOD.replace(",smile,", ",,", 1), r"line 3 \(scan_id 's1_smile'\): empty expression"),
    (GOOD.replace("expression,", ""), r"line 1 \(header\): missing required columns \['expression'\]"),
    (GOOD.replace("s1,smile,", "s1,smile,extra,", 1), r"line 3: 5 fields, but the header has 4"),
    (GOOD.replace("scans/s1_smile.ply", "scans/s1_smile.png"),
     r"line 3 .*has an unsupported file type"),
    (GOOD.replace("path\n", "path,nose_x\n", 1), r"line 1 \(header\): nose columns come together"),
    ("scan_id,subject,expression,path\n", r"m\.csv: manifest has a header but no scans"),
    ("", r"m\.csv: manifest is empty"),
    ("scan_id,subject,expression,path,path\n", r"duplicate columns \['path'\]"),
    # one file on macOS, Windows and SMB shares
    (GOOD.replace("s1_smile,", "S1_neutral,", 1),
     r"line 3 \(scan_id 'S1_neutral'\): scan ids 'S1_neutral' and 's1_neutral' \(line 2\) "
     r"differ only in letter case"),
    (GOOD.replace("s2_neutral,s2,", "s2_neutral,S1,", 1),
     r"line 4 .*subject labels 'S1' and 's1' \(line 2\) differ only in letter case"),
    # ids name files whose temporaries must stay within 255 bytes
    (GOOD.replace("s1_smile,", "s" * 101 + ",", 1), r"line 3: scan id 'sss.*is 101 characters"),
    (GOOD.replace("s1,smile,", "s" * 240 + ",smile,", 1),
     r"line 3 .*subject label 'sss.*is 240 characters"),
])
def test_bad_manifests(dataset, text, pattern):
    with pytest.raises(ManifestError, match=pattern):
        read_manifest(_write(dataset / "m.csv", text))


def test_longest_ids_fit_every_output_and_rejection_marker(dataset, tmp_path):
    from facegeo.data.manifest import SCAN_ID_MAX_LENGTH
    from facegeo.workflow.jobs import CURVE_OUTPUTS, FRAME_OUTPUTS, frame_paths
    from facegeo.workflow.rejection import read_rejection, write_rejected

    sid = "s" * SCAN_ID_MAX_LENGTH
    df = read_manifest(_write(dataset / "m.csv", GOOD.replace("s1_smile,", sid + ",", 1)))
    assert sid in df["scan_id"].tolist()
    files = list(frame_paths(tmp_path, sid).values())
    folders = [f"{tmp_path}/{CURVE_OUTPUTS['store'].format(scan=sid)}"]
    write_rejected(files, folders, sid, "read", "unreadable")
    assert all(read_rejection(p)["scan_id"] == sid for p in files + folders)
    assert len(FRAME_OUTPUTS) == 5


def test_ids_that_pandas_reads_as_missing_stay_text_in_every_table(dataset, tmp_path):
    """NA, null, None, nan pass the manifest; every table facegeo reads keeps them as text."""
    from pathlib import Path

    from facegeo.io.tables import read_table

    ids = ["NA", "null", "None", "nan"]
    for sid in ids:
        (dataset / "scans" / f"{sid}.ply").write_bytes(b"ply\n")
    subjects = ["N/A", "NULL", "nan", "-NaN"]
    text = "scan_id,subject,expression,path\n" + "".join(
        f"{sid},{sub},neutral,scans/{sid}.ply\n" for sid, sub in zip(ids, subjects))
    df = read_manifest(_write(dataset / "m.csv", text))
    assert df["scan_id"].tolist() == ids
    table = tmp_path / "scans.csv"
    df.to_csv(table, index=False)
    assert pd.read_csv(table)["scan_id"].isna().all()  # what a plain read does
    for all_text in (False, True):
        back = read_table(table, all_text=all_text)
        assert back["scan_id"].tolist() == ids
        assert back["subject"].tolist() == subjects
    ranks = tmp_path / "ranks.csv"
    pd.DataFrame({"scan_id": ids, "subject": ids, "rank": [1, 2, 1, ""]}).to_csv(ranks, index=False)
    back = read_table(ranks)
    assert back["subject"].tolist() == ids and back["rank"].isna().tolist() == [0, 0, 0, 1]
    # every workflow script reads its tables through read_table
    scripts = Path(__file__).resolve().parents[1] / "workflow" / "scripts"
    for script in scripts.glob("*.py"):
        assert "read_csv" not in script.read_text(), script.name


def test_bad_nose_values(dataset):
    head = "scan_id,subject,expression,path,nose_x,nose_y,nose_z\n"
    for row, problem in (("1,2,", "all three"), ("1,x,3", "not numbers"),
                         ("1,inf,3", "not finite")):
        text = head + f"a,s,n,scans/s1_smile.ply,{row}\n"
        with pytest.raises(ManifestError, match=rf"m\.csv: line 2 \(scan_id 'a'\): .*{problem}"):
            read_manifest(_write(dataset / "m.csv", text))


def test_symlink_escape_rejected(dataset, tmp_path):
    outside = tmp_path / "elsewhere.ply"
    outside.write_bytes(b"ply\n")
    (dataset / "scans" / "link.ply").symlink_to(outside)
    text = "scan_id,subject,expression,path\na,s,n,scans/link.ply\n"
    with pytest.raises(ManifestError, match=r"line 2 .*leaves the data-set folder.*elsewhere"):
        read_manifest(_write(dataset / "m.csv", text))
    # A symlink that stays inside is fine.
    (dataset / "scans" / "inside.ply").symlink_to(dataset / "scans" / "s1_smile.ply")
    text = "scan_id,subject,expression,path\na,s,n,scans/inside.ply\n"
    df = read_manifest(_write(dataset / "m.csv", text))
    assert df["path"][0] == str((dataset / "scans" / "s1_smile.ply").resolve())


def test_missing_manifest(tmp_path):
    with pytest.raises(ManifestError, match=r"nope\.csv: no such manifest file"):
        read_manifest(tmp_path / "nope.csv")


def test_check_files_off(dataset):
    text = GOOD.replace("scans/s1_smile.ply", "scans/later.ply")
    df = read_manifest(_write(dataset / "m.csv", text), check_files=False)
    assert df["path"][1].endswith("later.ply")


def test_write_manifest_round_trip_and_determinism(dataset):
    rows = [{"scan_id": "s1_neutral", "subject": "s1", "expression": "neutral",
             "path": str(dataset / "scans" / "s1_neutral.ply")},  # absolute: made relative
            {"scan_id": "s1_smile", "subject": "s1", "expression": "smile",
             "path": "scans/s1_smile.ply"}]
    out = dataset / "manifest.csv"
    write_manifest(out, rows)
    assert out.read_text() == ("scan_id,subject,expression,path\n"
                               "s1_neutral,s1,neutral,scans/s1_neutral.ply\n"
                               "s1_smile,s1,smile,scans/s1_smile.ply\n")
    first = out.read_bytes()
    df = read_manifest(out)
    write_manifest(out, df)  # a read table writes back to the same bytes
    assert out.read_bytes() == first
    assert not [p for p in dataset.iterdir() if p.name.endswith(".tmp")]


def test_write_manifest_optional_columns_and_errors(dataset):
    rows = [{"scan_id": "a", "subject": "s", "expression": "n", "path": "scans/s1_smile.ply",
             "nose_x": 0.1, "nose_y": 2.0, "nose_z": -3.25}]
    out = dataset / "m.csv"
    write_manifest(out, rows)
    assert out.read_text().splitlines() == [
        "scan_id,subject,expression,path,nose_x,nose_y,nose_z",
        "a,s,n,scans/s1_smile.ply,0.1,2.0,-3.25"]
    df = read_manifest(out)
    assert df["nose_x"][0] == 0.1
    bad = [({**rows[0], "scan_id": "a/b"}, "not allowed"),
           ({**rows[0], "path": "../x.ply"}, "outside the manifest's folder"),
           ({**rows[0], "colour": "red"}, "unknown columns"),
           ({k: v for k, v in rows[0].items() if k != "subject"}, "missing subject")]
    for row, problem in bad:
        with pytest.raises(ManifestError, match=problem):
            write_manifest(dataset / "bad.csv", [row])
    with pytest.raises(ManifestError, match="duplicate scan_id 'a'"):
        write_manifest(dataset / "bad.csv", rows + rows)
    assert not (dataset / "bad.csv").exists()


def test_truth_round_trip(tmp_path):
    rows = pd.DataFrame({"scan_id": ["a", "b"], "nose_x": [1.0, 1 / 3],
                         "nose_y": [0.0, -2.5], "nose_z": [100.0, 1e-7]})
    path = tmp_path / "truth.csv"
    write_truth(path, rows)
    back = read_truth(path)
    assert back.index.tolist() == ["a", "b"]
    np.testing.assert_array_equal(back.to_numpy(), rows[["nose_x", "nose_y", "nose_z"]].to_numpy())
    path.write_text("scan_id,nose_x,nose_y,nose_z\na,1,2,nan\n")
    with pytest.raises(ManifestError, match=r"truth\.csv: line 2: .*not finite"):
        read_truth(path)
    with pytest.raises(ManifestError, match="not finite"):
        write_truth(tmp_path / "t2.csv", [{"scan_id": "a", "nose_x": math.nan,
                                            "nose_y": 0, "nose_z": 0}])


def test_scan_options_from_the_manifest_and_from_the_table_read_back(dataset, tmp_path):
    tsv = ("scan_id\tsubject\texpression\tpath\tunits\tnose_x\tnose_y\tnose_z\n"
           "s1_neutral\ts1\tneutral\tscans/s1_neutral.ply\tcm\t1.5\t-2\t30\n"
           "s1_smile\ts1\tsmile\tscans/s1_smile.ply\t\t\t\t\n")
    df = read_manifest(_write(dataset / "m.tsv", tsv))
    # the workflow writes the table as CSV and reads it back as text
    df.to_csv(tmp_path / "scans.csv", index=False)
    back = pd.read_csv(tmp_path / "scans.csv", keep_default_na=False,
                       dtype={"scan_id": str, "subject": str, "expression": str, "path": str})
    for table in (df, back):
        assert scan_options(table.iloc[0], "mm") == {"units": "cm",
                                                     "nose_tip": [1.5, -2.0, 30.0]}
        assert scan_options(table.iloc[1], "auto") == {"units": "auto", "nose_tip": None}
    # a table without the optional columns
    plain = read_manifest(_write(dataset / "manifest.csv", GOOD))
    assert scan_options(plain.iloc[0], "m") == {"units": "m", "nose_tip": None}
    assert scan_options({"units": " mm ", "nose_x": 1, "nose_y": 2}, "cm") == {
        "units": "mm", "nose_tip": None}


def test_subject_labels_must_be_usable_as_file_names():
    check_subjects(pd.DataFrame({"subject": ["s1", "A-2.b"]}), "m.csv")
    with pytest.raises(ManifestError, match=r"m.csv: subject label 'a/b'"):
        check_subjects(pd.DataFrame({"subject": ["s1", "a/b"]}), "m.csv")
