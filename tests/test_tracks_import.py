"""Importers of recorded tracks (traffic.tracks): hand-written highD / NGSIM files, files in the
layout of the official NGSIM export (calibration.ngsim_export), real NGSIM I-80 trajectories
(tests/data), and the errors: one line naming file, row, column or vehicle; nothing written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from socialdrive import cli
from socialdrive.calibration.ngsim_export import SMALL, pairs_to_layout, write_ngsim_export
from socialdrive.calibration.tracks import add_leaders, vehicle_table
from socialdrive.traffic.tracks import (
    FEET,
    TracksFileError,
    canonical_name,
    import_tracks,
    list_tracks,
    read_tracks,
    recording_periods,
)
from socialdrive.traffic.trajectory import Trajectory

DATA = Path(__file__).parent / "data"

HIGHD_TRACKS = """frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,precedingId,followingId,laneId
1,1,10.0,20.0,4.0,2.0,20.0,0.0,0.0,0.0,2,0,5
2,1,10.8,20.0,4.0,2.0,20.0,0.0,0.0,0.0,2,0,5
3,1,11.6,20.1,4.0,2.0,20.0,2.5,0.0,0.0,2,0,5
2,2,30.0,20.0,5.0,2.0,25.0,0.0,0.0,0.0,0,1,5
3,2,31.0,20.0,5.0,2.0,25.0,0.0,0.0,0.0,0,1,5
1,3,300.0,8.0,4.5,1.8,-30.0,-1.0,0.0,0.0,0,0,2
2,3,298.8,8.0,4.5,1.8,-30.0,-1.0,0.0,0.0,0,0,2
3,3,297.6,8.0,4.5,1.8,-30.0,-1.0,0.0,0.0,0,0,2
"""
HIGHD_META = """id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection
1,4.0,2.0,1,3,3,Car,2
2,5.0,2.0,2,3,2,Car,2
3,4.5,1.8,1,3,3,Truck,1
"""
HIGHD_RECORDING = """id,frameRate,locationId,duration,upperLaneMarkings,lowerLaneMarkings
1,25,2,0.12,4.0;7.8;11.6,17.0;20.8;24.6
"""


def write_highd(tmp_path, tracks=HIGHD_TRACKS, meta=HIGHD_META, recording=HIGHD_RECORDING):
    (tmp_path / "07_tracks.csv").write_text(tracks)
    (tmp_path / "07_tracksMeta.csv").write_text(meta)
    (tmp_path / "07_recordingMeta.csv").write_text(recording)
    return tmp_path / "07_tracks.csv"


def ngsim_rows(vehicles=((4, 0, 100.0, 50.0, 2), (9, 2, 40.0, 45.0, 3)), frames=30):
    """Vehicles (id, first frame, Local_Y [ft], speed [ft/s], lane) at 10 Hz, one per row block."""
    lines = [
        "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_Length,v_Width,"
        "v_Class,v_Vel,v_Acc,Lane_ID,Preceding,Following,Space_Headway,Time_Headway"
    ]
    for vid, first, y0, speed, lane in vehicles:
        for k in range(frames):
            lines.append(
                f"{vid},{first + k},{frames},{1118846979700 + 100 * (first + k)},{12.0 * lane:.1f},"
                f"{y0 + speed * 0.1 * k:.3f},0,0,15.0,6.0,2,{speed + (-3 if k % 2 else 3):.1f},0,{lane},0,0,0,0"
            )
    return "\n".join(lines) + "\n"


def test_highd_import_normalises_direction_and_uses_centres(tmp_path):
    out = tmp_path / "tracks.parquet"
    result = import_tracks(write_highd(tmp_path), "highd", out, progress=False)
    assert (result["vehicles"], result["frames"], result["rows"]) == (3, 3, 8)
    assert result["dt"] == pytest.approx(1 / 25) and result["total_frames_checked"]
    traj = Trajectory.load(out)
    assert traj.x.shape == (3, 3) and traj.dt == pytest.approx(0.04)
    meta = traj.meta
    assert meta["vehicle_id"] == [1, 2, 3]
    assert meta["direction"] == ["+x", "+x", "-x"]
    assert meta["length"] == [4.0, 5.0, 4.5] and meta["vehicle_class"] == ["Car", "Car", "Truck"]
    assert meta["source"]["lane_markings"] == {"upper": [4.0, 7.8, 11.6], "lower": [17.0, 20.8, 24.6]}
    # +x vehicle: centre of the box.
    assert traj.x[:, 0] == pytest.approx([12.0, 12.8, 13.6])
    assert traj.y[2, 0] == pytest.approx(21.1) and traj.vy[2, 0] == pytest.approx(2.5)
    # vehicle 2 enters at frame 2: absent (NaN) before.
    assert np.isnan(traj.x[0, 1]) and traj.x[1, 1] == pytest.approx(32.5)
    # -x vehicle turned by 180 degrees: x increases, speed positive, y mirrored.
    assert traj.x[:, 2] == pytest.approx([-302.25, -301.05, -299.85])
    assert np.all(np.diff(traj.x[:, 2]) > 0)
    assert traj.vx[:, 2] == pytest.approx([30.0] * 3) and traj.vy[0, 2] == pytest.approx(1.0)
    assert traj.y[0, 2] == pytest.approx(-8.9)
    assert traj.lane[:, 2].tolist() == [2, 2, 2] and traj.kind.tolist() == ["HV"] * 3


def test_highd_folder_one_file_three_files_and_any_row_order_give_the_same_table(tmp_path):
    tracks = write_highd(tmp_path)
    import_tracks(tracks, "highd", tmp_path / "a.parquet", progress=False)
    import_tracks(tmp_path, "highd", tmp_path / "b.parquet", progress=False)
    import_tracks(
        [tracks, tmp_path / "07_tracksMeta.csv", tmp_path / "07_recordingMeta.csv"],
        None,
        tmp_path / "c.parquet",
        progress=False,
    )
    import_tracks(tmp_path / "07_recordingMeta.csv", None, tmp_path / "d.parquet", progress=False)
    shuffled = tmp_path / "shuffled"
    shuffled.mkdir()
    lines = HIGHD_TRACKS.splitlines()
    body = lines[1:]
    np.random.default_rng(0).shuffle(body)
    write_highd(shuffled, "\n".join([lines[0], *body]) + "\n")
    import_tracks(shuffled, "highd", tmp_path / "e.parquet", progress=False)
    ref, _ = read_tracks(tmp_path / "a.parquet")
    for name in "bcde":
        other, _ = read_tracks(tmp_path / f"{name}.parquet")
        assert other.equals(ref), name


@pytest.mark.parametrize(
    "case, expected",
    [
        ("missing column", "07_tracks.csv, row 1, column 'xVelocity': missing column"),
        ("not a number", "07_tracks.csv, row 4, column 'y': 'abc' is not a number"),
        ("frame rate 0", "07_recordingMeta.csv, row 2, column 'frameRate': frame rate 0 must be > 0 Hz"),
        (
            "bad direction",
            "07_tracksMeta.csv, row 3, column 'drivingDirection': 3 is not 1 (-x, upper carriageway) or 2",
        ),
        (
            "cut file",
            "07_tracks.csv, row 8: truncated: vehicle 3 has 2 of its 3 rows (numFrames); 1 vehicle(s) miss rows",
        ),
        ("no meta row", "07_tracks.csv, row 7, column 'id': vehicle 3 has no row in 07_tracksMeta.csv"),
        (
            "off its carriageway",
            "07_tracks.csv, row 7, column 'y': vehicle 3 (drivingDirection 1) drives at y 8.90 m, "
            "outside its carriageway 4.00-11.60 m (upperLaneMarkings",
        ),
        ("two different rows", "07_tracks.csv, row 10: vehicle 1 has two different rows for frame 3 (rows 4 and 10)"),
    ],
)
def test_malformed_highd_is_one_line_naming_file_row_column_and_writes_nothing(tmp_path, case, expected):
    files = {"tracks": HIGHD_TRACKS, "meta": HIGHD_META, "recording": HIGHD_RECORDING}
    replace = {
        "missing column": ("tracks", "xVelocity,", "speed,"),
        "not a number": ("tracks", "3,1,11.6,20.1", "3,1,11.6,abc"),
        "frame rate 0": ("recording", "1,25,", "1,0,"),
        "bad direction": ("meta", "2,5.0,2.0,2,3,2,Car,2", "2,5.0,2.0,2,3,2,Car,3"),
    }
    if case in replace:
        which, old, new = replace[case]
        files[which] = files[which].replace(old, new)
    tracks, meta, recording = files["tracks"], files["meta"], files["recording"]
    if case == "cut file":
        tracks = "\n".join(tracks.splitlines()[:-1]) + "\n"  # the cut falls at a line end
    elif case == "no meta row":
        meta = "\n".join(meta.splitlines()[:-1]) + "\n"
    elif case == "off its carriageway":
        # vehicle 3 (direction 1, centre y 8.9 m) and the upper carriageway moved away from it
        recording = recording.replace("4.0;7.8;11.6,17.0;20.8;24.6", "30.0;33.8;37.6,40.0;43.8;47.6")
        expected = expected.replace("4.00-11.60", "30.00-37.60")
    elif case == "two different rows":
        tracks = tracks + "3,1,12.4,20.1,4.0,2.0,20.0,0.0,0.0,0.0,2,0,5\n"
    path = write_highd(tmp_path, tracks, meta, recording)
    out = tmp_path / "tracks.parquet"
    out.write_bytes(b"previous")
    with pytest.raises(TracksFileError) as info:
        import_tracks(path, "highd", out, progress=False)
    message = str(info.value)
    assert message.startswith(expected), message
    assert "\n" not in message
    assert out.read_bytes() == b"previous"  # untouched
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp") or ".tmp." in p.name] == []


def test_highd_cut_file_can_be_dropped_or_kept(tmp_path):
    path = write_highd(tmp_path, "\n".join(HIGHD_TRACKS.splitlines()[:-1]) + "\n")
    dropped = import_tracks(path, "highd", tmp_path / "d.parquet", progress=False, partial="drop")
    kept = import_tracks(path, "highd", tmp_path / "k.parquet", progress=False, partial="keep")
    assert (dropped["vehicles"], dropped["rows"], dropped["partial_vehicles"]) == (2, 5, 1)
    assert (kept["vehicles"], kept["rows"], kept["partial_vehicles"]) == (3, 7, 1)


def test_ngsim_import_converts_feet_and_smooths_speeds(tmp_path):
    path = tmp_path / "us101.csv"
    path.write_text(ngsim_rows())
    out = tmp_path / "t.parquet"
    result = import_tracks(path, "ngsim", out, progress=False)
    assert (result["vehicles"], result["frames"], result["dt"]) == (2, 32, 0.1)
    traj = Trajectory.load(out)
    length = 15.0 * FEET
    assert traj.meta["length"][0] == pytest.approx(round(length, 4))
    assert traj.meta["width"][0] == pytest.approx(round(6.0 * FEET, 4))
    # Local_Y is the front bumper in feet; x is the centre in metres (away from the smoothed ends).
    assert traj.x[10, 0] == pytest.approx((100.0 + 50.0 * 1.0) * FEET - length / 2, abs=1e-6)
    # Speeds from the smoothed positions: 50 ft/s exactly inside, not the noisy v_Vel (47 / 53).
    assert traj.vx[5:25, 0] == pytest.approx(np.full(20, 50.0 * FEET), abs=1e-6)
    assert traj.y[4, 1] == pytest.approx(36.0 * FEET)
    assert np.isnan(traj.x[0, 1]) and traj.lane[5, 1] == 3
    assert traj.meta["vehicle_id"] == [4, 9]


def test_recording_periods_follow_the_frame_clock():
    # Two periods of one location (Frame_ID restarts), one of another; offsets jitter by a millisecond.
    loc = np.array([0, 0, 0, 0, 1])
    frame = np.array([10, 11, 10, 11, 10])
    gt = np.array([1_000_000 + 1000, 1_000_000 + 1101, 1_900_000 + 1000, 1_900_000 + 1100, 5000])
    assert recording_periods(loc, gt, frame).tolist() == [1, 1, 2, 2, 1]
    assert canonical_name(" \ufeffV_LENGTH ") == "v_length"


@pytest.fixture
def export(tmp_path):
    """A small file in the official export's layout: us-101 (2 periods, reused ids 1-3, lanes 1-2)
    and peachtree (directions 2 and 4 on lane 1), rows in time order, 2 duplicate rows a period."""
    path = tmp_path / "Next_Generation_Simulation__NGSIM__Vehicle_Trajectories_and_Supporting_Data.csv"
    info = write_ngsim_export(path, SMALL, seed=0)
    return path, info


def test_official_layout_imports_with_vehicles_keyed_by_location_period_and_id(export, tmp_path):
    path, info = export
    header = path.read_text().splitlines()[0]
    assert ",v_length,v_Width," in header and header.endswith(",Location")
    first_ids = [int(line.split(",")[0]) for line in path.read_text().splitlines()[1:6]]
    assert first_ids != sorted(first_ids) or len(set(first_ids)) > 1  # not grouped by vehicle
    listing = list_tracks(path)
    assert set(listing["locations"]) == {"us-101", "peachtree"}
    us = listing["locations"]["us-101"]["periods"]
    assert sorted(us) == [1, 2] and us[1]["vehicles"] == 3 and us[2]["vehicles"] == 3
    assert us[1]["start"].startswith("2005-06-15 07:49:") and us[2]["start"].startswith("2005-06-15 08:04:")
    out = tmp_path / "all.parquet"
    result = import_tracks(path, None, out, progress=False)
    assert result["vehicles"] == 10 and result["duplicates_dropped"] == 6
    assert result["rows"] == info["rows"] - 6
    assert result["locations"] == {
        "peachtree": {"vehicles": 4, "rows": pytest.approx(result["locations"]["peachtree"]["rows"]), "periods": [1]},
        "us-101": {"vehicles": 6, "rows": result["locations"]["us-101"]["rows"], "periods": [1, 2]},
    }
    df, header = read_tracks(out)
    meta = header["meta"]
    assert sorted(zip(meta["location"], meta["period"], meta["vehicle_id"])) == sorted(
        [("peachtree", 1, v) for v in (1, 2, 3, 4)] + [("us-101", p, v) for p in (1, 2) for v in (1, 2, 3)]
    )
    assert set(meta["direction"]) == {"+x", "northbound", "southbound"}
    # Frames never shared between two (location, period) blocks.
    blocks = [(b["first_frame"], b["last_frame"]) for b in header["meta"]["blocks"]]
    assert all(a[1] < b[0] for a, b in zip(blocks, blocks[1:]))
    block_of = {(b["location"], b["period"]): (b["first_frame"], b["last_frame"]) for b in meta["blocks"]}
    for v in range(header["n_vehicles"]):
        lo, hi = block_of[(meta["location"][v], meta["period"][v])]
        f = df.loc[df["vehicle"] == v, "frame"]
        assert lo <= f.min() and f.max() <= hi
    # Every vehicle drives towards +x, the southbound ones included.
    for v, g in df.groupby("vehicle"):
        assert g.sort_values("frame")["x"].iloc[-1] > g.sort_values("frame")["x"].iloc[0], meta["direction"][v]
    # A leader is only ever of the same direction and lane (peachtree: both directions on lane 1).
    d = add_leaders(df, vehicle_table(header))
    led = d[d["leader"] >= 0]
    assert len(led)
    direction = np.array(meta["direction"])
    assert (direction[led["vehicle"]] == direction[led["leader"]]).all()
    assert set(direction[led["vehicle"]]) >= {"northbound", "southbound"}


def test_location_and_period_filters_and_their_errors(export, tmp_path):
    path, _ = export
    r = import_tracks(path, "ngsim", tmp_path / "p.parquet", progress=False, location=["PEACHTREE"])
    assert r["vehicles"] == 4 and set(r["locations"]) == {"peachtree"}
    r = import_tracks(path, "ngsim", tmp_path / "u.parquet", progress=False, location=["us-101"], period=[2])
    assert r["vehicles"] == 3 and r["locations"]["us-101"]["periods"] == [2]
    with pytest.raises(TracksFileError, match=r"location 'i-80' is not in the file \(it holds: peachtree, us-101\)"):
        import_tracks(path, "ngsim", tmp_path / "x.parquet", progress=False, location=["i-80"])
    with pytest.raises(TracksFileError, match=r"period 3 is not in the selected locations \(periods: 1, 2; see"):
        import_tracks(path, "ngsim", tmp_path / "x.parquet", progress=False, location=["us-101"], period=[3])
    assert not (tmp_path / "x.parquet").exists()


def test_a_cut_export_is_reported_as_truncated(export, tmp_path):
    path, _ = export
    lines = path.read_text().splitlines()
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join(lines[:-40]) + "\n")  # cut at a line end: every line complete
    with pytest.raises(TracksFileError) as info:
        import_tracks(cut, "ngsim", tmp_path / "o.parquet", progress=False)
    message = str(info.value)
    assert message.startswith(f"cut.csv, row {len(lines) - 40}: truncated: vehicle ")
    assert "rows (Total_Frames)" in message and "(peachtree, period 1)" in message and "\n" not in message
    assert not (tmp_path / "o.parquet").exists()
    kept = import_tracks(cut, "ngsim", tmp_path / "k.parquet", progress=False, partial="keep")
    assert kept["vehicles"] == 10 and kept["partial_vehicles"] >= 1
    half = tmp_path / "half.csv"
    half.write_text("\n".join(lines[:-40]) + "\n" + lines[-40][:9])  # cut in the middle of a line
    with pytest.raises(
        TracksFileError, match=rf"^half.csv, row {len(lines) - 39}: has \d+ fields where the header has 25"
    ):
        import_tracks(half, "ngsim", tmp_path / "o.parquet", progress=False)


@pytest.mark.parametrize(
    "edit, expected",
    [
        ("empty", "i80.csv, row 13, column 'v_Width': empty value (a number is required)"),
        ("text", "i80.csv, row 13, column 'Local_Y': 'abc' is not a number"),
        ("conflict", "i80.csv, row 62: vehicle 4 (period 1) has two different rows for frame 5 (rows 7 and 62)"),
        ("total", "i80.csv, column 'Total_Frames': vehicle 4 (period 1) has 30 rows but Total_Frames says 29"),
        (
            "direction",
            "i80.csv, row 2, column 'Direction': 7 is not a direction (accepted: 1 east, 2 north, 3 west, "
            "4 south, or blank)",
        ),
        ("column", "i80.csv, row 1, column 'Lane_ID': missing column"),
        (
            "reused id",
            "i80.csv, row 62: vehicle 4 (period 1) has two different rows for frame 5 (rows 7 and 62) (no "
            "Global_Time column: a Vehicle_ID reused in another recording period cannot be told apart)",
        ),
    ],
)
def test_malformed_ngsim_names_row_and_column(tmp_path, edit, expected):
    text = ngsim_rows().splitlines()
    if edit == "empty":
        text[12] = text[12].replace(",15.0,6.0,", ",15.0,,")
    elif edit == "text":
        parts = text[12].split(",")
        parts[5] = "abc"
        text[12] = ",".join(parts)
    elif edit in ("conflict", "reused id"):
        parts = text[6].split(",")
        parts[5] = "999.0"
        text.append(",".join(parts))  # vehicle 4, frame 5 again, elsewhere
        if edit == "reused id":  # ... in a file without Global_Time
            text = [",".join(p for i, p in enumerate(line.split(",")) if i != 3) for line in text]
    elif edit == "total":
        text = [text[0]] + [line.replace(",30,", ",29,", 1) if line.startswith("4,") else line for line in text[1:]]
    elif edit == "direction":
        text[0] += ",Direction"
        text[1:] = [line + (",7" if i == 0 else ",") for i, line in enumerate(text[1:])]
    elif edit == "column":
        text[0] = text[0].replace("Lane_ID", "Lane")
    path = tmp_path / "i80.csv"
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(TracksFileError) as info:
        import_tracks(path, "ngsim", tmp_path / "o.parquet", progress=False)
    assert str(info.value).startswith(expected), str(info.value)
    assert not (tmp_path / "o.parquet").exists()


def test_real_ngsim_trajectories_in_the_published_layout(tmp_path):
    """Real I-80 trajectories (tests/data/README.md) written in the portal's layout, rows shuffled:
    every vehicle is found, with its recorded leader as the leader of its pair."""
    pairs = pd.read_parquet(DATA / "ngsim_i80_pairs.parquet")
    pairs = pairs[pairs["pair_id"].isin(sorted(pairs["pair_id"].unique())[:12])]
    path = tmp_path / "i80_real.csv"
    written = pairs_to_layout(pairs, path, seed=1)
    listing = list_tracks(path)
    period = listing["locations"]["i-80"]["periods"][1]
    assert period["vehicles"] == written["vehicles"] and period["start"].startswith("2005-04-13 1")
    out = tmp_path / "i80.parquet"
    result = import_tracks(path, None, out, progress=False)
    assert result["vehicles"] == written["vehicles"] and result["rows"] == written["rows"]
    df, header = read_tracks(out)
    ids = np.array(header["meta"]["vehicle_id"])
    d = add_leaders(df, vehicle_table(header))
    d["vehicle_id"] = ids[d["vehicle"]]
    d["leader_id"] = np.where(d["leader"] >= 0, ids[np.maximum(d["leader"], 0)], -1)
    frame0 = header["meta"]["blocks"][0]["frame_id_first"]
    d["frame_id"] = d["frame"] + frame0
    joined = pairs.merge(d, on=["vehicle_id", "frame_id"])
    assert len(joined) == len(pairs)
    agree = (joined["leader_id"] == joined["preceding"]).mean()
    assert agree > 0.97, agree
    # The gap the importer's centres give is the recorded bumper-to-bumper gap (smoothing aside).
    recorded = joined["preceding_local_y"] - joined["local_y"] - joined["preceding_length"]
    ok = joined["leader_id"] == joined["preceding"]
    assert np.median(np.abs(joined.loc[ok, "gap"] - recorded[ok])) < 0.05


def test_import_tracks_command(tmp_path, capsys, export):
    path = write_highd(tmp_path)
    out = tmp_path / "t.parquet"
    assert cli.main(["import-tracks", "--format", "highd", str(path), "--out", str(out), "--no-progress"]) == 0
    assert "3 vehicles, 3 frames at 25 Hz, 8 rows" in capsys.readouterr().out
    (tmp_path / "07_recordingMeta.csv").write_text("id,frameRate\n1,0\n")
    assert cli.main(["import-tracks", "--format", "highd", str(path), "--out", str(tmp_path / "u.parquet")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "socialdrive import-tracks: error: 07_recordingMeta.csv, row 2, column 'frameRate': frame rate 0 must be > 0 Hz"
    )
    with pytest.raises(SystemExit) as info:
        cli.main(["import-tracks", "--format", "waymo", str(path), "--out", str(out)])
    assert info.value.code == 2 and "invalid choice: 'waymo'" in capsys.readouterr().err
    csv_path, _ = export
    assert cli.main(["import-tracks", "--list", str(csv_path)]) == 0
    listing = capsys.readouterr().out
    assert "us-101" in listing and "peachtree" in listing and " PDT .. " in listing
    assert cli.main(["import-tracks", str(csv_path)]) == 2
    assert "--out is required" in capsys.readouterr().err
    assert cli.main(["import-tracks", str(csv_path), "--location", "lankershim", "--out", str(out)]) == 2
    assert "location 'lankershim' is not in the file (it holds: peachtree, us-101)" in capsys.readouterr().err
    assert (
        cli.main(
            [
                "import-tracks",
                str(csv_path),
                "--period",
                "2",
                "--location",
                "us-101",
                "--out",
                str(tmp_path / "p2.parquet"),
                "--no-progress",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert (
        "3 vehicles" in printed
        and "us-101: periods 2, 3 vehicles" in printed
        and "2 exact duplicate rows dropped" in printed
    )
