from mocagen.cli import main

raise SystemExit(main())
