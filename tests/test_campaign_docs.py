"""docs/campaigns.md: its complete example is a valid spec and its key table names every key."""

import re
from pathlib import Path

from ptac_cosim.campaign import CAMPAIGN_KEYS, KINDS, METRICS, load_campaign

DOC = Path(__file__).resolve().parents[1] / "docs" / "campaigns.md"


def test_the_example_spec_loads(tmp_path):
    (block,) = re.findall(r"```toml\n(.*?)```", DOC.read_text(), flags=re.S)
    path = tmp_path / "my-campaign.toml"
    path.write_text(block)
    spec = load_campaign(path)
    assert spec.name == "my-campaign" and spec.samples == 100 and spec.seed == 1
    assert spec.tol == 1e-6 and spec.settle_tol == 1e-3


def test_every_key_kind_and_metric_is_documented():
    text = DOC.read_text()
    table = text.split("**`[campaign]`**", 1)[1].split("**`[set]`**", 1)[0]
    documented = set(re.findall(r"^\| `(\w+)` \|", table, flags=re.M))
    assert documented == CAMPAIGN_KEYS
    for kind, params in KINDS.items():
        assert re.search(rf"^\| `{kind}` \| " + ", ".join(f"`{p}`" for p in params), text, flags=re.M), kind
    for metric in METRICS:
        assert f"`{metric}`" in table, metric
