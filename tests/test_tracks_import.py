"""Importers of recorded tracks (traffic.tracks) on small hand-written files, and their errors."""
from __future__ import annotations

import numpy as np
import pytest

from socialdrive import cli
from traffic.trajectory import Trajectory
from traffic.tracks import FEET, TracksFileError, import_tracks, read_tracks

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
HIGHD_RECORDING = """id,frameRate,locationId,duration
1,25,2,0.12
"""


def write_highd(tmp_path, tracks=HIGHD_TRACKS, meta=HIGHD_META, recording=HIGHD_RECORDING):
    (tmp_path / "07_tracks.csv").write_text(tracks)
    (tmp_path / "07_tracksMeta.csv").write_text(meta)
    (tmp_path / "07_recordingMeta.csv").write_text(recording)
    return tmp_path / "07_tracks.csv"


def ngsim_rows(vehicles=((4, 0, 100.0, 50.0, 2), (9, 2, 40.0, 45.0, 3)), frames=30):
    """Vehicles (id, first frame, Local_Y [ft], speed [ft/s], lane) at 10 Hz, one per row block."""
    lines = ["Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_Length,v_Width,"
             "v_Class,v_Vel,v_Acc,Lane_ID,Preceding,Following,Space_Headway,Time_Headway"]
    for vid, first, y0, speed, lane in vehicles:
        for k in range(frames):
            lines.append(f"{vid},{first + k},{frames},{1118846979700 + 100 * (first + k)},{12.0 * lane:.1f},"
                         f"{y0 + speed * 0.1 * k:.3f},0,0,15.0,6.0,2,{speed + (-3 if k % 2 else 3):.1f},0,{lane},0,0,0,0")
    return "\n".join(lines) + "\n"


def test_highd_import_normalises_direction_and_uses_centres(tmp_path):
    out = tmp_path / "tracks.parquet"
    result = import_tracks(write_highd(tmp_path), "highd", out, progress=False)
    assert (result["vehicles"], result["frames"], result["rows"]) == (3, 3, 8)
    assert result["dt"] == pytest.approx(1 / 25)
    traj = Trajectory.load(out)
    assert traj.x.shape == (3, 3) and traj.dt == pytest.approx(0.04)
    meta = traj.meta
    assert meta["vehicle_id"] == [1, 2, 3]
    assert meta["direction"] == ["+x", "+x", "-x"]
    assert meta["length"] == [4.0, 5.0, 4.5] and meta["vehicle_class"] == ["Car", "Car", "Truck"]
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


def test_highd_directory_and_small_chunks_give_the_same_file(tmp_path):
    tracks = write_highd(tmp_path)
    a = import_tracks(tracks, "highd", tmp_path / "a.parquet", progress=False)
    b = import_tracks(tmp_path, "highd", tmp_path / "b.parquet", progress=False, chunk_rows=2)
    assert a["rows"] == b["rows"]
    da, _ = read_tracks(tmp_path / "a.parquet")
    db, _ = read_tracks(tmp_path / "b.parquet")
    assert da.sort_values(["vehicle", "frame"]).reset_index(drop=True).equals(
        db.sort_values(["vehicle", "frame"]).reset_index(drop=True))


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


@pytest.mark.parametrize("case, expected", [
    ("missing column", "07_tracks.csv, row 1, column 'xVelocity': missing column"),
    ("not a number", "07_tracks.csv, row 4, column 'y': 'abc' is not a number"),
    ("frame rate 0", "07_recordingMeta.csv, row 2, column 'frameRate': frame rate 0 must be > 0 Hz"),
    ("unsorted frames", "07_tracks.csv, row 3, column 'frame': frame 1 of vehicle 1 follows frame 2"),
    ("split vehicle", "07_tracks.csv, row 10, column 'id': the rows of vehicle 1 are not contiguous"),
    ("bad direction", "07_tracksMeta.csv, row 3, column 'drivingDirection': 3 is not 1 (-x) or 2 (+x)"),
])
def test_malformed_highd_is_one_line_naming_file_row_column_and_writes_nothing(tmp_path, case, expected):
    tracks, meta, recording = HIGHD_TRACKS, HIGHD_META, HIGHD_RECORDING
    if case == "missing column":
        tracks = tracks.replace("xVelocity,", "speed,")
    elif case == "not a number":
        tracks = tracks.replace("3,1,11.6,20.1", "3,1,11.6,abc")
    elif case == "frame rate 0":
        recording = recording.replace("1,25,", "1,0,")
    elif case == "unsorted frames":
        tracks = tracks.replace("2,1,10.8", "0,1,10.8").replace("1,1,10.0", "2,1,10.0").replace("0,1,10.8", "1,1,10.8")
    elif case == "split vehicle":
        tracks = tracks + "4,1,12.4,20.1,4.0,2.0,20.0,0.0,0.0,0.0,2,0,5\n"
    elif case == "bad direction":
        meta = meta.replace("2,5.0,2.0,2,3,2,Car,2", "2,5.0,2.0,2,3,2,Car,3")
    path = write_highd(tmp_path, tracks, meta, recording)
    out = tmp_path / "tracks.parquet"
    out.write_bytes(b"previous")
    with pytest.raises(TracksFileError) as info:
        import_tracks(path, "highd", out, progress=False)
    message = str(info.value)
    assert message.startswith(expected), message
    assert "\n" not in message
    assert out.read_bytes() == b"previous"  # untouched
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_malformed_ngsim_names_row_and_column(tmp_path):
    text = ngsim_rows().splitlines()
    text[12] = text[12].replace(",15.0,6.0,", ",15.0,,")  # an empty v_Width
    path = tmp_path / "i80.csv"
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(TracksFileError, match=r"^i80.csv, row 13, column 'v_Width': '' is not a number"):
        import_tracks(path, "ngsim", tmp_path / "o.parquet", progress=False)
    assert not (tmp_path / "o.parquet").exists()


def test_import_tracks_command(tmp_path, capsys):
    path = write_highd(tmp_path)
    out = tmp_path / "t.parquet"
    assert cli.main(["import-tracks", "--format", "highd", str(path), "--out", str(out), "--no-progress"]) == 0
    assert "3 vehicles, 3 frames at 25 Hz, 8 rows" in capsys.readouterr().out
    (tmp_path / "07_recordingMeta.csv").write_text("id,frameRate\n1,0\n")
    assert cli.main(["import-tracks", "--format", "highd", str(path), "--out", str(tmp_path / "u.parquet")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("socialdrive import-tracks: error: 07_recordingMeta.csv, row 2, column 'frameRate': "
                   "frame rate 0 must be > 0 Hz")
    with pytest.raises(SystemExit) as info:
        cli.main(["import-tracks", "--format", "waymo", str(path), "--out", str(out)])
    assert info.value.code == 2 and "invalid choice: 'waymo'" in capsys.readouterr().err
