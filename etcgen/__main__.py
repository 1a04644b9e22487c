from etcgen.cli import main

raise SystemExit(main())
