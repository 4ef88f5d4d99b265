"""WordNet paraphrases for SFT (`data.lexicon`, `training.paraphrase`): the reader parses WordNet's database
lines, the table holds only phrases of the training templates, and a paraphrase replaces only those phrases,
never a word of the scene, deterministically, leaving scene, goal and reference output alone."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from scenes.reader import load_scene
from tgpo_embodied.data import lexicon, wording
from tgpo_embodied.data.lexicon import SynonymTable, WordNetError
from tgpo_embodied.task import Task
from tgpo_embodied.training.config import ConfigError, SFTRunConfig
from tgpo_embodied.training.paraphrase import paraphrase, paraphrase_tasks, scene_words

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "coffee_scene.json"

# Three synsets in WordNet 3.0's data-file format (offset, lexfile, type, hex word count, word + lex id pairs,
# pointer count, pointers, gloss), with the licence header's leading spaces on the first line.
_VERB = """  1 This software and database is being provided to you
01510399 35 v 03 put 0 set 0 place 0 001 @ 01850315 v 0000 | put into a certain place
01515791 35 v 02 switch_on 0 turn_on 0 000 | cause to operate
02204692 40 v 02 fetch 0 bring 0 000 | go or come after and bring or take back
"""
_NOUN = "03619890 06 n 02 kettle 0 boiler 0 000 | a metal pot\n"
_ADJ = "00001740 00 a 02 able 0 capable(p) 0 000 | having the skills\n"


def _wordnet(folder: Path, *, split_nouns: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "data.verb").write_text(_VERB, encoding="latin-1")
    (folder / "data.adj").write_text(_ADJ, encoding="latin-1")
    (folder / "data.adv").write_text("", encoding="latin-1")
    if split_nouns:
        (folder / "data.noun1").write_text(_NOUN, encoding="latin-1")
        (folder / "data.noun2").write_text("", encoding="latin-1")
    else:
        (folder / "data.noun").write_text(_NOUN, encoding="latin-1")
    return folder


def test_reader_parses_synsets_and_split_noun_files(tmp_path):
    synsets = lexicon.read_wordnet_synsets(_wordnet(tmp_path / "a", split_nouns=True))
    assert ("put", "set", "place") in synsets and ("switch on", "turn on") in synsets
    assert ("kettle", "boiler") in synsets and ("able", "capable") in synsets  # the (p) marker is dropped
    assert len(synsets) == 5


def test_reader_names_a_missing_file_and_a_bad_line(tmp_path):
    with pytest.raises(WordNetError, match=r"no data\.noun"):
        lexicon.read_wordnet_synsets(tmp_path)
    folder = _wordnet(tmp_path / "b")
    (folder / "data.verb").write_text("01510399 35 v zz put 0\n", encoding="latin-1")
    with pytest.raises(WordNetError, match=r"data\.verb:1: not a WordNet data line"):
        lexicon.read_wordnet_synsets(folder)


def test_frame_phrases_skip_slots_and_stop_words_and_expand_alternatives():
    phrases = lexicon.frame_phrases(["[fetch|grab] {obj} for {me}", "switch on the {dev}"])
    assert {"fetch", "grab", "switch", "switch on", "switch on the"} <= phrases
    assert "for" not in phrases and "the" not in phrases and "obj" not in phrases
    assert not any("fetch" in p and "grab" in p for p in phrases)  # alternatives never meet


def test_table_joins_every_synset_of_a_phrase(tmp_path):
    synsets = lexicon.read_wordnet_synsets(_wordnet(tmp_path))
    table = lexicon.synonym_table(synsets, {"put", "turn on", "bring", "teapot"})
    assert table.synonyms == {"put": ("place", "set"), "turn on": ("switch on",), "bring": ("fetch",)}
    assert table.longest == 2
    path = lexicon.write_table(table, tmp_path / "t.json")
    assert lexicon.load_table(path).synonyms == table.synonyms


def test_load_table_names_a_missing_or_broken_file(tmp_path):
    with pytest.raises(WordNetError, match="no synonym table"):
        lexicon.load_table(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text('{"words": {}}', encoding="utf-8")
    with pytest.raises(WordNetError, match="not a synonym table"):
        lexicon.load_table(tmp_path / "bad.json")


def test_shipped_table_holds_only_training_wording():
    table = lexicon.load_table()
    training = lexicon.frame_phrases(lexicon.training_template_texts())
    assert table.synonyms and set(table.synonyms) <= training
    assert "bring" in table.synonyms and "fetch" in table.synonyms["bring"]
    test_only = lexicon.frame_phrases(wording.template_texts("test")) - training
    assert not test_only & set(table.synonyms)   # no test-only phrase is ever a key
    assert (lexicon.TABLE_PATH.parent / "WORDNET_LICENSE.txt").is_file()


_TABLE = SynonymTable({"bring": ("fetch", "convey"), "switch on": ("turn on",), "lamp": ("lantern",),
                       "please": ("delight",)})


def test_paraphrase_replaces_table_phrases_and_keeps_the_rest():
    text = "Bring the mug to Ana, please."
    seen = {paraphrase(text, _TABLE, 1.0, random.Random(k)) for k in range(20)}
    assert seen <= {f"{a} the mug to Ana, {b}." for a in ("Fetch", "Convey") for b in ("delight",)}
    one = paraphrase("switch on the lamp and bring tea", _TABLE, 0.1, random.Random(3))
    original = set(["switch", "on", "the", "lamp", "and", "bring", "tea"])
    assert any(w not in original for w in one.split(" "))
    assert paraphrase("open the fridge", _TABLE, 0.5, random.Random(0)) == "open the fridge"


def test_paraphrase_changes_max_one_or_a_share_of_the_words():
    text = "bring tea, bring cake, bring jam, bring milk, bring bread"   # 10 words, 5 replaceable
    for rate, changed in ((0.1, 1), (0.3, 3), (1.0, 5)):
        out = paraphrase(text, _TABLE, rate, random.Random(0))
        assert out.count("bring") == 5 - changed


def test_scene_words_are_protected():
    task = Task(id="t", category="easy", instruction="Bring me the lamp, please.", scene=load_scene(SCENE),
                goal=_goal(), reference_output="out")
    words = scene_words(task)
    assert {"lamp", "mug", "nightstand"} <= words
    out = paraphrase(task.instruction, _TABLE, 1.0, random.Random(0), words)
    assert "lamp" in out and "lantern" not in out


def _goal():
    from planner.goals import GoalSpec

    return GoalSpec.from_json({"conditions": []})


def test_paraphrase_tasks_is_seeded_off_by_default_and_touches_only_the_instruction():
    base = Task(id="t", category="easy", instruction="Bring the book to Ana.", scene=load_scene(SCENE),
                goal=_goal(), reference_output="out")
    tasks = [base] * 12
    assert paraphrase_tasks(tasks, 0.0, 0.1, seed=1, table=_TABLE) == tasks
    a = paraphrase_tasks(tasks, 0.5, 0.1, seed=1, table=_TABLE)
    assert [t.instruction for t in a] == [t.instruction for t in paraphrase_tasks(tasks, 0.5, 0.1, 1, _TABLE)]
    changed = [t for t in a if t.instruction != base.instruction]
    assert 0 < len(changed) < len(tasks)
    assert all(t.scene is base.scene and t.goal == base.goal and t.reference_output == "out" for t in a)
    assert SFTRunConfig().paraphrase_share == 0.0
    with pytest.raises(ConfigError, match="paraphrase_rate"):
        SFTRunConfig(paraphrase_rate=0).validate()


def test_cli_builds_the_table_and_names_a_folder_that_is_not_wordnet(tmp_path, capsys):
    from tgpo_embodied.cli import main

    out = tmp_path / "table.json"
    assert main(["data", "synonyms", "--wordnet", str(_wordnet(tmp_path / "wn")), "--out", str(out)]) == 0
    table = lexicon.load_table(out)
    assert table.synonyms["bring"] == ("fetch",) and "turn on" in table.synonyms["switch on"]
    assert main(["data", "synonyms", "--wordnet", str(tmp_path), "--out", str(out)]) == 2
    assert "is this a WordNet 3.0 dict folder?" in capsys.readouterr().err
