# segforce nightly validation on a self-hosted runner with Debian bookworm's YADE (apt-get install yade; the build
# dependencies are installed by tools/setup.sh if missing). Register the runner with the labels below: a 2-core CPU
# machine as "segforce-cpu", a CUDA machine as "segforce-gpu". The history of the nights lives on the runner
# ($HOME/segforce-nightly/history.jsonl, outside the checkout that each job wipes) and travels with every report.
name: nightly validation

on:
  schedule:
    - cron: "0 1 * * *"    # every night: reduced size, the figures that fit 2 h on 2 cores
    - cron: "0 4 * * 0"    # Sundays: figure 4 (R = 3) at reduced size
    - cron: "0 2 * * 6"    # Saturdays: paper size on the GPU machine
  workflow_dispatch:
    inputs:
      size:
        description: "smoke, reduced or paper"
        default: "reduced"
      figures:
        description: "comma-separated figures (empty: what fits the budget)"
        default: ""
      gpu:
        description: "paper-size night on the GPU runner"
        type: boolean
        default: false

jobs:
  cpu:
    if: github.event_name == 'workflow_dispatch' && !inputs.gpu || github.event.schedule == '0 1 * * *' || github.event.schedule == '0 4 * * 0'
    runs-on: [self-hosted, linux, segforce-cpu]
    timeout-minutes: 200
    steps:
      - uses: actions/checkout@v4
      - name: build
        run: bash tools/setup.sh build
      - name: nightly
        env:
          SIZE: ${{ inputs.size || 'reduced' }}
          FIGURES: ${{ github.event.schedule == '0 4 * * 0' && 'fig4' || inputs.figures }}
        run: |
          mkdir -p "$HOME/segforce-nightly"
          validation/schedule/nightly.sh --size "$SIZE" ${FIGURES:+--figures "$FIGURES"} --offload cpu --cores 2 --budget-hours 2 \
            --out nightly-out --runs "$HOME/segforce-nightly/runs-$GITHUB_RUN_ID" --history "$HOME/segforce-nightly/history.jsonl"
      - name: keep the history with the report
        if: always()
        run: cp "$HOME/segforce-nightly/history.jsonl" nightly-out/ 2>/dev/null || true
      - name: publish the report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: nightly-report-${{ github.run_id }}
          path: |
            nightly-out/report.html
            nightly-out/report.json
            nightly-out/history.jsonl
            nightly-out/figures/*/*.png
            nightly-out/figures/*/metrics.json
          retention-days: 90
      - name: drop the raw runs (checkpoints are large; the report keeps what matters)
        if: always()
        run: rm -rf "$HOME/segforce-nightly/runs-$GITHUB_RUN_ID"

  gpu:
    if: github.event_name == 'workflow_dispatch' && inputs.gpu || github.event.schedule == '0 2 * * 6'
    runs-on: [self-hosted, linux, segforce-gpu]
    timeout-minutes: 300
    steps:
      - uses: actions/checkout@v4
      - name: build (with CUDA)
        run: bash tools/setup.sh build
      - name: paper-size night
        env:
          FIGURES: ${{ inputs.figures }}
        run: |
          mkdir -p "$HOME/segforce-nightly"
          # one GPU is one worker; a reduced run of flow (a) costs ~0.075 min there (the R = 3 paper protocol took 17 min on an H100)
          validation/schedule/nightly.sh --size paper --gpu --cores 1 --ref-run-minutes 0.075 --budget-hours 4 \
            ${FIGURES:+--figures "$FIGURES"} --out nightly-out --runs "$HOME/segforce-nightly/paper-runs-$GITHUB_RUN_ID" \
            --history "$HOME/segforce-nightly/history.jsonl"
      - name: keep the history with the report
        if: always()
        run: cp "$HOME/segforce-nightly/history.jsonl" nightly-out/ 2>/dev/null || true
      - name: publish the report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: paper-report-${{ github.run_id }}
          path: |
            nightly-out/report.html
            nightly-out/report.json
            nightly-out/history.jsonl
            nightly-out/figures/*/*.png
            nightly-out/figures/*/metrics.json
          retention-days: 180
      - name: drop the raw runs
        if: always()
        run: rm -rf "$HOME/segforce-nightly/paper-runs-$GITHUB_RUN_ID"
