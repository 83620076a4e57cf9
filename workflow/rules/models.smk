# Stage 5: LiDAR models trained on each variant's labels, evaluated on the held-out test frames,
# and the paper's Tables 2 and 3 with the claims (architecture sections 1, 2 and 7).


rule train:
    input:
        unpack(training_inputs),
        split_check="results/split_check.json",
    output:
        model="results/models/{task}/{variant}/seed{seed}/model.pt",
        normalisation="results/models/{task}/{variant}/seed{seed}/normalisation.yaml",
        config="results/models/{task}/{variant}/seed{seed}/train_config.yaml",
        curve_csv="results/models/{task}/{variant}/seed{seed}/loss.csv",
        curve_png=report(
            "results/models/{task}/{variant}/seed{seed}/loss.png",
            caption="../report/loss_curve.rst",
            category="Training",
            subcategory="{task}",
            labels={"task": "{task}", "variant": "{variant}", "seed": "{seed}"},
        ),
    log:
        "results/logs/train/{task}/{variant}/seed{seed}.log",
    benchmark:
        "results/benchmarks/train/{task}/{variant}/seed{seed}.tsv"
    conda:
        ENV
    threads: config["training"]["threads"]
    resources:
        mem_mb=mem_mb_of("train"),
        runtime=training_runtime,
        gpu=training_gpus,
    params:
        training=training_params,
        seed=config["seed"],
    script:
        "../scripts/train.py"


rule evaluate:
    input:
        unpack(evaluation_inputs),
        split_check="results/split_check.json",
    output:
        metrics="results/metrics/{task}/{variant}.json",
        predictions=directory("results/predictions/{task}/{variant}"),
    log:
        "results/logs/evaluate/{task}/{variant}.log",
    benchmark:
        "results/benchmarks/evaluate/{task}/{variant}.tsv"
    conda:
        ENV
    threads: config["training"]["threads"]
    resources:
        mem_mb=mem_mb_of("evaluate"),
        runtime=runtime_of("evaluate"),
        gpu=training_gpus,
    params:
        training=targets.evaluation_params(config),
        panoptic_min_points=config["labels"]["panoptic_min_points"],
    script:
        "../scripts/evaluate.py"


rule model_tables:
    input:
        metrics=targets.model_metrics(config),
    output:
        table2_csv=report(
            "results/tables/table2.csv",
            caption="../report/table2.rst",
            category="Tables",
        ),
        table2_md="results/tables/table2.md",
        table2_tex="results/tables/table2.tex",
        table2_protocol_csv=report(
            "results/tables/table2_protocol.csv",
            caption="../report/table2.rst",
            category="Tables",
        ),
        table2_protocol_md="results/tables/table2_protocol.md",
        table2_protocol_tex="results/tables/table2_protocol.tex",
        table3_csv=report(
            "results/tables/table3.csv",
            caption="../report/table3.rst",
            category="Tables",
        ),
        table3_md="results/tables/table3.md",
        table3_tex="results/tables/table3.tex",
        table3_protocol_csv=report(
            "results/tables/table3_protocol.csv",
            caption="../report/table3.rst",
            category="Tables",
        ),
        table3_protocol_md="results/tables/table3_protocol.md",
        table3_protocol_tex="results/tables/table3_protocol.tex",
        claims_csv=report(
            "results/tables/claims.csv",
            caption="../report/claims.rst",
            category="Tables",
        ),
        claims_md="results/tables/claims.md",
    log:
        "results/logs/model_tables.log",
    benchmark:
        "results/benchmarks/model_tables.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("model_tables"),
        runtime=runtime_of("model_tables"),
    params:
        training=targets.evaluation_params(config),
    script:
        "../scripts/model_tables.py"


rule prediction_figures:
    input:
        unpack(prediction_figure_inputs),
    output:
        panels=report(
            "results/figures/predictions.png",
            caption="../report/predictions.rst",
            category="Models",
        ),
        bev=report(
            "results/figures/predictions_bev.png",
            caption="../report/predictions_bev.rst",
            category="Models",
        ),
    log:
        "results/logs/prediction_figures.log",
    benchmark:
        "results/benchmarks/prediction_figures.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("prediction_figures"),
        runtime=runtime_of("prediction_figures"),
    params:
        shown=targets.prediction_figure_variants(config),
    script:
        "../scripts/prediction_figures.py"
