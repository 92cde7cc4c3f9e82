from animatronic.cli import main

raise SystemExit(main())
