# A rare-event risk map: P(max |alpha| > 0.05 rad) of the crane with LQR and LQR+ff over the
# white-noise level, by subset simulation (500 samples per level, p0 = 0.1, at most 6
# levels: down to ~1e-6), one chunk per cell and controller; 120 s paths.
#   offshore-gym campaign run examples/campaign_rare.yaml
#   offshore-gym campaign report examples/campaign_rare.yaml --out out/campaign_rare
name: rare-map
env_id: OffshoreCrane-v0
axes:
  sigma: [0.005, 0.01, 0.02]
controllers: [lqr, lqr_ff]
episodes: 500
horizon_steps: 240
event: {quantity: alpha, threshold: 0.05}
budget: 1.0e-4
seed: 2026
method: subset
rare: {p0: 0.1, max_levels: 6}
