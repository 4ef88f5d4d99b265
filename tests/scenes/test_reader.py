"""The tolerant reader: sources, each normalisation and its report, errors, and the real demo scenes."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from scenes.graph import SceneGraph, SceneGraphError
from scenes.reader import (
    MERGED_STATE,
    MOVED_TO_OBJECTS,
    REMOVED_ACTOR_LINK,
    RENAMED_DUPLICATE,
    RENAMED_STATE,
    Normalisation,
    ReadResult,
    load_scene,
    read_scene,
)


def clean_dict() -> dict:
    """A valid scene that needs no normalisation."""
    return {
        "rooms": [{"name": "kitchen_1", "states": {"is_clean": True}}],
        "furnitures": [{"name": "fridge_2", "type": "fridge", "states": {"is_clean": True, "is_open": False}},
                       {"name": "table_3", "type": "table", "states": {}}],
        "objects": [{"name": "cup_4", "type": "cup", "states": {"is_clean": True}}],
        "agent": [{"name": "agent_0", "location": "kitchen_1", "object_in_hand": None}],
        "person": [{"name": "person_0", "location": "kitchen_1"}],
        "links": [["kitchen_1", "fridge_2", "in"], ["kitchen_1", "table_3", "in"],
                  ["table_3", "cup_4", "on"]],
    }


# ---------------------------------------------------------------------- sources
def test_a_clean_dict_reads_unchanged_with_an_empty_report():
    data = clean_dict()
    result = read_scene(data)
    assert isinstance(result, ReadResult)
    assert result.report == []
    assert result.graph.to_dict() == clean_dict()
    assert data == clean_dict()  # the caller's mapping is not modified


def test_sources_path_str_path_json_text_and_dict_agree(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(clean_dict()), encoding="utf-8")
    graphs = [read_scene(path).graph, read_scene(str(path)).graph,
              read_scene(json.dumps(clean_dict(), indent=2)).graph, read_scene(clean_dict()).graph]
    assert all(g == graphs[0] for g in graphs)
    assert load_scene(path) == graphs[0]
    assert isinstance(load_scene(clean_dict()), SceneGraph)


def test_the_input_mapping_is_not_modified_by_normalisation():
    data = clean_dict()
    data["furnitures"][0]["states"] = {"is_opened": False}
    data["links"].append(["kitchen_1", "agent_0", "in"])
    before = copy.deepcopy(data)
    read_scene(data)
    assert data == before


# ---------------------------------------------------------------------- normalisations
def test_is_opened_is_renamed_in_place_and_reported():
    data = clean_dict()
    data["furnitures"][0]["states"] = {"is_clean": True, "is_opened": True, "is_powerable": True}
    result = read_scene(data)
    states = result.graph.entity("fridge_2").states
    assert list(states) == ["is_clean", "is_open", "is_powerable"]  # same position, new name
    assert states["is_open"] is True
    assert result.report == [Normalisation(RENAMED_STATE, "fridge_2", "state is_opened renamed to is_open")]
    assert str(result.report[0]) == "[renamed_state] fridge_2: state is_opened renamed to is_open"


def test_is_opened_that_repeats_is_open_is_dropped_and_reported():
    data = clean_dict()
    data["furnitures"][0]["states"] = {"is_open": False, "is_opened": False}
    result = read_scene(data)
    assert result.graph.entity("fridge_2").states == {"is_open": False}
    assert [n.kind for n in result.report] == [MERGED_STATE]


def test_is_opened_that_contradicts_is_open_is_an_error():
    data = clean_dict()
    data["furnitures"][0]["states"] = {"is_open": False, "is_opened": True}
    with pytest.raises(SceneGraphError) as info:
        read_scene(data)
    assert info.value.problems == ["furniture fridge_2 has both is_open=false and is_opened=true; "
                                   "they disagree, so neither is trusted"]


def test_actor_links_into_rooms_are_removed_and_reported():
    data = clean_dict()
    data["links"] += [["kitchen_1", "agent_0", "in"], ["kitchen_1", "person_0", "in"]]
    result = read_scene(data)
    assert result.graph.links == read_scene(clean_dict()).graph.links
    assert [(n.kind, n.entity) for n in result.report] == [(REMOVED_ACTOR_LINK, "agent_0"),
                                                           (REMOVED_ACTOR_LINK, "person_0")]
    assert "agent's location" in result.report[0].detail


def test_actor_link_that_contradicts_the_location_is_an_error():
    data = clean_dict()
    data["rooms"].append({"name": "hall_9", "states": {}})
    data["links"].append(["hall_9", "agent_0", "in"])
    with pytest.raises(SceneGraphError) as info:
        read_scene(data)
    assert info.value.problems == ['link ["hall_9", "agent_0", "in"] puts agent agent_0 in room hall_9, '
                                   "but its location is kitchen_1; cannot tell which is right"]


def test_other_actor_links_are_left_for_the_validator():
    data = clean_dict()
    data["links"].append(["table_3", "agent_0", "on"])
    with pytest.raises(SceneGraphError, match="agent agent_0 cannot be in a link"):
        read_scene(data)


def test_furniture_on_furniture_moves_to_objects_and_is_reported():
    data = clean_dict()
    data["furnitures"] += [{"name": "apple_5", "type": "apple", "states": {}},
                           {"name": "tray_6", "type": "tray", "states": {}}]
    data["links"] += [["table_3", "tray_6", "on"], ["tray_6", "apple_5", "on"]]  # a chain: both move
    result = read_scene(data)
    graph = result.graph
    assert [e.name for e in graph.furnitures] == ["fridge_2", "table_3"]
    assert [e.name for e in graph.objects] == ["cup_4", "apple_5", "tray_6"]
    assert graph.category("apple_5") == "object"
    assert [str(n) for n in result.report] == [
        "[moved_to_objects] apple_5: listed under furnitures but is on furniture tray_6; moved to objects",
        "[moved_to_objects] tray_6: listed under furnitures but is on furniture table_3; moved to objects"]


def test_furniture_in_a_room_stays_furniture_whatever_its_type():
    data = clean_dict()
    data["furnitures"].append({"name": "apple_5", "type": "apple", "states": {}})
    data["links"].append(["kitchen_1", "apple_5", "in"])
    result = read_scene(data)
    assert result.graph.category("apple_5") == "furniture" and result.report == []


def test_identical_duplicates_on_different_parents_are_renamed_and_reported():
    data = clean_dict()
    data["objects"].append({"type": "cup", "states": {"is_clean": True}, "name": "cup_4"})  # other key order
    data["links"].append(["fridge_2", "cup_4", "in"])
    result = read_scene(data)
    graph = result.graph
    assert [e.name for e in graph.objects] == ["cup_4", "cup_5"]  # 5: one above every number in use
    assert graph.parent("cup_4").parent == "table_3" and graph.parent("cup_5").parent == "fridge_2"
    [note] = result.report
    assert (note.kind, note.entity) == (RENAMED_DUPLICATE, "cup_4")
    assert "renamed to cup_5" in note.detail and "in fridge_2" in note.detail


def test_duplicates_that_differ_are_not_repaired():
    data = clean_dict()
    data["objects"].append({"name": "cup_4", "type": "mug", "states": {}})
    data["links"].append(["fridge_2", "cup_4", "in"])
    with pytest.raises(SceneGraphError) as info:
        read_scene(data)
    assert any("name cup_4 is used by 2 entities" in p for p in info.value.problems)
    assert any("object cup_4 has 2 parents" in p for p in info.value.problems)


def test_repair_errors_and_validation_problems_come_together():
    data = clean_dict()
    data["furnitures"][0]["states"] = {"is_open": True, "is_opened": False}
    data["objects"][0]["states"] = {"is_clean": "yes"}
    data["agent"] = []
    with pytest.raises(SceneGraphError) as info:
        read_scene(data)
    problems = info.value.problems
    assert len(problems) == 3
    assert "fridge_2" in problems[0] and "disagree" in problems[0]
    assert "no agent" in problems[1]
    assert 'object cup_4: state is_clean must be true or false, got "yes"' in problems[2]
    assert str(info.value).count("\n") == 2


# ---------------------------------------------------------------------- bad inputs
def test_missing_file(tmp_path):
    missing = tmp_path / "nope.json"
    for source in (missing, str(missing)):
        with pytest.raises(SceneGraphError) as info:
            read_scene(source)
        assert str(info.value) == f"scene file not found: {missing}"


def test_a_directory_is_not_readable(tmp_path):
    with pytest.raises(SceneGraphError, match=f"cannot read scene file {tmp_path}: "):
        read_scene(tmp_path)


def test_invalid_json_in_a_file_and_in_text(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"rooms": [}', encoding="utf-8")
    with pytest.raises(SceneGraphError) as info:
        read_scene(path)
    assert str(info.value) == f"scene file {path} is not valid JSON: Expecting value (line 1, column 12)"
    with pytest.raises(SceneGraphError, match=r"scene JSON text is not valid JSON: .*\(line 1, column 2\)"):
        read_scene("{rooms: []}")


def test_non_utf8_file(tmp_path):
    path = tmp_path / "latin1.json"
    path.write_bytes(b'{"rooms": ["caf\xe9"]}')
    with pytest.raises(SceneGraphError, match="is not UTF-8 text"):
        read_scene(path)


@pytest.mark.parametrize("text, kind", [("[1, 2]", "array"), ("42", "number"), ('"x"', "string"),
                                        ("null", "null")])
def test_non_object_top_level(text, kind, tmp_path):
    message = "the top level of a scene graph must be a JSON object"
    with pytest.raises(SceneGraphError, match=f"{message} .*got {kind}$"):
        read_scene(text)
    path = tmp_path / "top.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SceneGraphError, match=f"^scene file {path}: {message}"):
        read_scene(path)


def test_empty_and_unsupported_sources():
    with pytest.raises(SceneGraphError, match="empty scene source"):
        read_scene("   ")
    with pytest.raises(SceneGraphError, match="cannot read a scene graph from a int"):
        read_scene(3)  # type: ignore[arg-type]


def test_a_state_value_yes_is_rejected_by_name(tmp_path):
    data = clean_dict()
    data["furnitures"][1]["states"] = {"is_clean": "yes"}
    path = tmp_path / "yes.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(SceneGraphError) as info:
        read_scene(path)
    assert str(info.value) == 'furniture table_3: state is_clean must be true or false, got "yes" (string)'


def test_structural_problems_surface_from_the_reader():
    with pytest.raises(SceneGraphError) as info:
        read_scene({"rooms": [{"states": {}}], "links": [["a", "b"]], "agent": []})
    assert info.value.problems == [
        "rooms[0] has no 'name'",
        'links[0] must be an array of 3 strings [parent, child, kind], got ["a", "b"]']


# ---------------------------------------------------------------------- the 20 real demo scenes
@pytest.fixture(scope="module")
def demo(tgpo_demo_dir: Path) -> dict[str, tuple[dict, ReadResult]]:
    files = sorted((tgpo_demo_dir / "scenes").glob("scene_graph_*.json"),
                   key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    assert len(files) == 20
    return {p.stem: (json.loads(p.read_text(encoding="utf-8")), read_scene(p)) for p in files}


def _raw_is_opened(raw: dict) -> int:
    return sum("is_opened" in e.get("states", {}) for s in ("rooms", "furnitures", "objects") for e in raw[s])


def test_every_demo_scene_reads_and_counts_its_is_opened_renames(demo):
    per_scene = {name: result.counts()[RENAMED_STATE] for name, (_, result) in demo.items()}
    assert per_scene == {name: _raw_is_opened(raw) for name, (raw, _) in demo.items()}
    assert sum(per_scene.values()) == 537  # the README's count, measured
    assert {n for n, c in per_scene.items() if c} == {f"scene_graph_{i}" for i in (4, *range(11, 21))}
    for _, result in demo.values():
        for entity in (*result.graph.rooms, *result.graph.furnitures, *result.graph.objects):
            assert "is_opened" not in entity.states
    assert all(result.counts()[MERGED_STATE] == 0 for _, result in demo.values())


def test_every_demo_scene_loses_exactly_its_two_actor_links(demo):
    for name, (raw, result) in demo.items():
        notes = [n for n in result.report if n.kind == REMOVED_ACTOR_LINK]
        assert sorted(n.entity for n in notes) == ["agent_0", "person_0"], name
        assert len(result.graph.links) == len(raw["links"]) - 2, name
        actors = {a.name for a in (*result.graph.agents, *result.graph.persons)}
        assert not any(link.child in actors or link.parent in actors for link in result.graph.links), name


def test_demo_scene_8_duplicate_potted_plant_is_split(demo):
    totals = {kind: sum(r.counts()[kind] for _, r in demo.values())
              for kind in (RENAMED_DUPLICATE, MOVED_TO_OBJECTS)}
    assert totals == {RENAMED_DUPLICATE: 1, MOVED_TO_OBJECTS: 0}
    graph = demo["scene_graph_8"][1].graph
    assert graph.parent("potted_plant_46").parent == "bench_7"
    assert graph.parent("potted_plant_101").parent == "dining_table_58"


def test_demo_scene_1_apple_stays_furniture(demo):
    graph = demo["scene_graph_1"][1].graph
    assert graph.category("apple_40") == "furniture"          # it is in a room ...
    assert [link.child for link in graph.children("apple_40")] == ["potted_plant_76"]  # ... and holds a plant


def test_normalised_demo_scenes_round_trip_exactly(demo):
    for name, (_, result) in demo.items():
        data = result.graph.to_dict()
        out = SceneGraph.from_dict(data).to_dict()
        assert out == data, name
        assert json.dumps(out) == json.dumps(data), name
        assert read_scene(data).report == [], name  # normalising is idempotent


def test_normalisation_reports_read_well(demo):
    report = demo["scene_graph_11"][1].report
    assert all(str(n).startswith(f"[{n.kind}] {n.entity}: ") for n in report)
