"""Render evaluate.py's JSON as the model card's markdown tables."""
import json
import sys

NAMES = {"radar_depth": "radar_depth (Stage 1)", "diffusion_radar_only": "radar-only diffusion (zero guidance)",
         "full_rgb": "full pipeline, camera rgb (smoky)", "full_blank": "full pipeline, blank (black) image",
         "rgb_depth": "rgb_depth baseline, camera rgb"}


def main():
    r = json.load(open(sys.argv[1]))
    conds = ["clear", "light", "medium", "heavy", "all"]
    for key, title in [("mae", "MAE (m)"), ("absrel", "AbsRel"), ("ssim", "SSIM"), ("ge", "gradient error (m/px)")]:
        n = {c: r["radar_depth"].get(c, {}).get("n", 0) for c in conds}
        print(f"\n{title}\n")
        print("| method | " + " | ".join(f"{c} (n={n[c]})" for c in conds) + " |")
        print("|---|" + "---:|" * len(conds))
        for m, nm in NAMES.items():
            if m in r:
                print(f"| {nm} | " + " | ".join(f"{r[m][c][key]:.3f}" if c in r[m] else "–" for c in conds) + " |")


if __name__ == "__main__":
    main()
