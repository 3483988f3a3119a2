#!/usr/bin/env python3
"""The profile at the plateau as a picture (issue 27): SR on val_seen, val_unseen and test of
each plateau run named below, grouped by agent, as a self-contained SVG (no libraries).
    python3 eval/plateau/profile_chart.py [runs/plateau] > eval/plateau/profile.svg
A run without its three eval reports is left out (and named on stderr)."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from summary_scores import score  # noqa: E402

root = sys.argv[1] if len(sys.argv) > 1 else "runs/plateau"
SPLITS = (("val_seen", "#4c72b0"), ("val_unseen", "#dd8452"), ("test", "#55a868"))
# Real R2R (val_seen, val_unseen; no test ground truth), from the reference digest: the Seq2Seq
# paper, Speaker-Follower's Table 1 row 4 (panoramic, no augmentation or pragmatics), EnvDrop's
# README (IL + RL: about 46 unseen, seen not given there).
R2R = {"Seq2Seq": (27.1, 19.6), "follower s1": (52.1, 31.2)}
RUNS = (  # (label, run)
    ("Seq2Seq", "seq2seq_s1_i8000"),
    ("Seq2Seq blind", "seq2seq_blind_s1_i8000"),
    ("follower s1", "follower_s1_i8000"),
    ("follower s2", "follower_s2_i8000"),
    ("follower s3", "follower_s3_i8000"),
    ("follower blind", "follower_blind_s1_i8000"),
    ("follower, r2r_terse", "follower_r2r_terse_s1_i8000"),
    ("follower blind, r2r_terse", "follower_blind_r2r_terse_s1_i8000"),
    ("follower, r2r_styled", "follower_r2r_styled_s1_i8000"),
    ("follower blind, r2r_styled", "follower_blind_r2r_styled_s1_i8000"),
    ("follower, r2r_variants", "follower_r2r_variants_s1_i8000"),
    ("EnvDrop IL+RL s1", "envdrop_il_rl_s1_i8000"),
    ("EnvDrop IL+RL s2", "envdrop_il_rl_s2_i8000"),
    ("EnvDrop IL+RL s3", "envdrop_il_rl_s3_i8000"),
    ("EnvDrop blind", "envdrop_il_rl_blind_s1_i8000"),
    ("EnvDrop + BT", "envdrop_bt_from_i8000_0.0001_constant_s1_i2000"),
)


def bars():
    rows = []
    for label, run in RUNS:
        values = [score(os.path.join(root, f"{run}.eval_{s}.txt")) for s, _ in SPLITS]
        if None in values:
            print(f"{run}: not decoded on every split, left out", file=sys.stderr)
            continue
        if label in R2R:
            rows.append((f"R2R {label.split()[0]} (digest)", list(R2R[label]) + [None]))
        rows.append((label, values))
    return rows


def svg(rows, top=60.0):
    label_w, bar_h, gap, plot_w = 190, 9, 8, 460
    height = 40 + len(rows) * (3 * bar_h + gap) + 30
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{label_w + plot_w + 60}" '
           f'height="{height}" font-family="sans-serif" font-size="11">',
           '<text x="8" y="16" font-size="13">Success rate (%) at the plateau, r2r seed 1 world '
           'unless named; checkpoint selected on val_unseen</text>']
    for i, (split, colour) in enumerate(SPLITS):
        x = label_w + i * 110
        out.append(f'<rect x="{x}" y="24" width="10" height="10" fill="{colour}"/>'
                   f'<text x="{x + 14}" y="33">{split}</text>')
    y = 44
    for label, values in rows:
        out.append(f'<text x="{label_w - 6}" y="{y + 1.5 * bar_h + 4}" '
                   f'text-anchor="end">{label}</text>')
        for (split, colour), v in zip(SPLITS, values):
            if v is None:
                y += bar_h
                continue
            w = plot_w * min(v, top) / top
            out.append(f'<rect x="{label_w}" y="{y}" width="{w:.1f}" height="{bar_h - 1}" '
                       f'fill="{colour}"/><text x="{label_w + w + 3:.1f}" y="{y + bar_h - 1}" '
                       f'font-size="9">{v:.1f}</text>')
            y += bar_h
        y += gap
    for t in range(0, int(top) + 1, 10):
        x = label_w + plot_w * t / top
        out.append(f'<line x1="{x:.1f}" y1="40" x2="{x:.1f}" y2="{y}" stroke="#ccc" '
                   f'stroke-width="0.5"/><text x="{x:.1f}" y="{y + 12}" '
                   f'text-anchor="middle">{t}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    sys.stdout.write(svg(bars()))
