from jifem.cli import console

console()
