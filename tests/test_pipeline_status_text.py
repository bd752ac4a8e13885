"""The runner's event and summary texts know every status flag of the FMU: a flag it did not know would
be written as "ok" (non-finite results, flag 16, were until the texts came from stewart_core's vocabulary)."""

import stewart_core as sc
from pipelines.record import status_text


def test_every_status_flag_has_its_own_text_and_none_reads_ok():
    texts = {int(flag): status_text(int(flag)) for flag in sc.Status if int(flag)}
    assert set(texts) == {1, 2, 4, 8, 16}
    assert "ok" not in texts.values()
    assert len(set(texts.values())) == len(texts)
    assert texts[16] == "non-finite result"
    assert status_text(0) == "ok"
    assert status_text(1 | 16) == f"{texts[1]} + {texts[16]}"
