"""Two collections' episodes compared record by record: every message, attachment and metadata
record equal, but the header's card, which is compared after upgrading its layout
(:func:`gripflow.datasets.card.upgrade_layout`).

The proof for a commit that changes the card's layout and so the episodes' bytes:
collect the golden collection with the old code and the new, then
``python -m tests.golden.compare OLD_DIR NEW_DIR``.
"""
import json
import sys
from pathlib import Path

from mcap.reader import make_reader

from gripflow.datasets.card import upgrade_layout

def records(path):
    """Every message, metadata record and attachment of one MCAP file."""
    out = {"messages": [], "metadata": {}, "attachments": []}
    with open(path, "rb") as f:
        r = make_reader(f)
        for schema, ch, msg in r.iter_messages(log_time_order=False):
            out["messages"].append((ch.topic, msg.log_time, msg.publish_time, msg.data))
        for m in r.iter_metadata():
            out["metadata"][m.name] = dict(m.metadata)
        for a in r.iter_attachments():
            out["attachments"].append((a.name, a.data))
    return out


def main(a_root: Path, b_root: Path) -> int:
    """Compare every episode under ``a_root`` with its namesake under ``b_root``; returns how many."""
    n = 0
    for fa in sorted(a_root.rglob("*.mcap")):
        fb = b_root / fa.relative_to(a_root)
        ra, rb = records(fa), records(fb)
        assert ra["messages"] == rb["messages"], f"{fa}: messages differ"
        assert ra["attachments"] == rb["attachments"], f"{fa}: attachments differ"
        ma, mb = ra["metadata"], rb["metadata"]
        assert ma.keys() == mb.keys(), f"{fa}: metadata records differ"
        for name in ma:
            for key in {k for k in ma[name].keys() | mb[name].keys() if ma[name].get(k) != mb[name].get(k)}:
                va, vb = json.loads(ma[name][key]), json.loads(mb[name][key])
                assert key == "card" and upgrade_layout(va) == vb, f"{fa}: {name}.{key} differs"
        n += 1
        print(f"{fa.relative_to(a_root)}: {len(ra['messages'])} messages identical; the header's card equal "
              "after upgrading its layout")
    return n


if __name__ == "__main__":
    print(main(Path(sys.argv[1]), Path(sys.argv[2])), "episodes compared")
