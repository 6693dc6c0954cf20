"""The whole manifest is checked at load: a hand-edited member, run, split, condition, network config,
hash or spec is refused with the member or field named."""

import copy
import json
import shutil

import pytest

pytest.importorskip("torch")

from populations.archive import ArchiveError, Population  # noqa: E402


CASES = {
    "member names a run that does not exist": (lambda m: m["members"][0].update(run="p9-s9-r9"),
                                                r"member '.*c000': run 'p9-s9-r9' is not one of the archive's runs"),
    "a split other than train / test": (lambda m: m["members"][0].update(split="validation"),
                                        r"member '.*c000': split 'validation': expected one of \['train', 'test'\]"),
    "an unknown condition key": (lambda m: m["members"][0]["condition"].update(colour="red"),
                                 r"member '.*c000': condition: unknown condition key 'colour'"),
    "a condition out of range": (lambda m: m["members"][0]["condition"]["itch"].update(along=1.7),
                                 r"member '.*c000': condition: .*itch\.along"),
    "a condition key missing": (lambda m: m["members"][0]["condition"]["itch"].pop("limb"),
                                r"member '.*c000': condition: incomplete"),
    "a penalty that is not its run's": (lambda m: m["members"][0]["condition"].update(human_action_penalty=0.5),
                                        r"member '.*c000': condition\.human_action_penalty 0\.5 is not its run's"),
    "a member listed twice": (lambda m: m["members"].append(copy.deepcopy(m["members"][0])), r"member '.*c000': listed twice"),
    "no members": (lambda m: m.update(members=[]), r"members: expected a non-empty list"),
    "a run listed twice": (lambda m: m["runs"].append(copy.deepcopy(m["runs"][0])), r"run '.*': listed twice"),
    "a network that does not fit the env": (lambda m: m["runs"][0]["networks"]["human"].update(in_dim=3),
                                            r"run '.*': networks\.human: in/out 3/\d+ do not fit ItchScratching"),
    "a network config with an unknown key": (lambda m: m["runs"][0]["networks"]["robot"].update(depth=9),
                                             r"run '.*': networks\.robot: not an MLP config"),
    "a negative penalty": (lambda m: m["runs"][0].update(human_action_penalty=-1), r"run '.*': human_action_penalty"),
    "a run file without a hash": (lambda m: m["runs"][0]["files"].update(human="runs/x/human.safetensors"),
                                  r"run '.*': files\.human 'runs/x/human\.safetensors' has no hash"),
    "a malformed hash": (lambda m: m["files"].update({next(iter(m["files"])): "abc"}), r"files\[.*\]: expected a sha256"),
    "a spec of another env": (lambda m: m["spec"].update(env_id="AssistiveReacher-v1"), r"spec: not a population spec \(.*unknown condition key 'itch'"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_hand_edited_manifest_is_refused_naming_the_field(case, mini_archive, tmp_path):
    change, message = CASES[case]
    archive = tmp_path / "edited"
    shutil.copytree(mini_archive, archive)
    manifest = json.loads((archive / "manifest.json").read_text())
    edited = copy.deepcopy(manifest)
    change(edited)
    (archive / "manifest.json").write_text(json.dumps(edited))
    with pytest.raises(ArchiveError, match=message):
        Population.load(str(archive))


def test_the_unedited_manifest_loads(mini_archive):
    assert len(Population.load(mini_archive).members()) == 4
