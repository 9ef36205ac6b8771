from ifo_bench.cli import main

raise SystemExit(main())
