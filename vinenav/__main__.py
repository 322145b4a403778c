from vinenav.cli import main

raise SystemExit(main())
